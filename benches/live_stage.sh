#!/usr/bin/env bash
# Recorder CPU of the 60 s full default set (LSL outlets on, as .ci/run records it), without
# and with a trajectory model attached to the scenario, for each binary given (e.g. the
# build of an older commit and this one, to compare in one run):
#   benches/live_stage.sh target/debug/graspdb [OTHER_BIN...]
# Prints per run: state, drops, posteriors written, recorder / live-wing / emulator CPU, and
# the tracker's and the trajectory stage's threads.
set -euo pipefail
[ $# -ge 1 ] || { echo "usage: $0 BIN [BIN...]" >&2; exit 2; }
cd "$(dirname "$0")/.."
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
{ cat src/default_config.toml; printf '\n[lsl]\noutlets = true\n'; } > "$work/full.toml"
first=$1
# A model to attach: two 13 s sessions, one per grasp, trained by the first binary.
for g in top side; do
    "$first" --data-dir "$work/data" --json record --scenario emu --subject e01 --label grasp=$g --duration 13s > /dev/null
done
"$first" --data-dir "$work/data" --json train trajectory --scenario emu --attach > /dev/null
report() {
    python3 - "$1" "$2" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
c, d = r["cpu"], r["duration_secs"]
drops = {s["topic"]: s["drops"] for s in r["streams"] if s["drops"]}
posteriors = sum(s["messages"] for s in r["streams"] if s["topic"].endswith("grasp_posterior"))
live = c.get("live_secs", 0.0)
threads = {k: round(v, 2) for k, v in c["threads"].items() if k.startswith(("live-", "dev-tracker", "writer"))}
print(f"{sys.argv[2]}: {r['state']}, drops {drops or 0}, {posteriors} posteriors; recorder {c['recorder_secs']:.2f} s "
      f"({100 * c['recorder_secs'] / d:.2f} % of one core), live wing {live:.2f} s ({100 * live / d:.2f} %), "
      f"emulators {c['emulator_secs']:.2f} s, over {d:.1f} s; {threads}")
PY
}
for bin in "$@"; do
    for scenario in plain emu; do
        "$bin" --data-dir "$work/data" --config "$work/full.toml" --json record --scenario "$scenario" \
            --subject s03 --duration 60s > "$work/run.json" 2> /dev/null
        report "$work/run.json" "$bin, scenario $scenario ($([ $scenario = emu ] && echo 'model attached' || echo 'no model'))"
    done
done
