#!/usr/bin/env bash
# The LSL outlets' cost: the full default set recorded with [lsl] outlets off, then on with a
# pylsl inlet on the tracker outlet (tests/python/lsl_peer.py). Prints drops and recorder CPU of each.
#
#   benches/lsl_outlets.sh [SECONDS] [BINARY]     (needs pip install pylsl)
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${2:-target/debug/graspdb}
secs=${1:-40}
w=$(mktemp -d)
{ cat src/default_config.toml; printf '\n[lsl]\noutlets = true\n'; } > "$w/on.toml"
python3 tests/python/lsl_peer.py config --out "$w/lsl_api.cfg"
"$bin" --data-dir "$w/off" --json record --scenario bench --subject s01 --duration ${secs}s > "$w/off.json"
LSLAPICFG="$w/lsl_api.cfg" python3 tests/python/lsl_peer.py inlet --name tracker --seconds $((secs-10)) --min 1000 > "$w/inlet.json" 2>/dev/null &
ip=$!
"$bin" --data-dir "$w/on" --config "$w/on.toml" --json record --scenario bench --subject s01 --duration ${secs}s > "$w/on.json"
wait $ip || true
for r in off on; do python3 - "$w/$r.json" $r <<'PY'
import json,sys
r=json.load(open(sys.argv[1])); c=r["cpu"]
drops=sum(s["drops"] for s in r["streams"])
print(f'{sys.argv[2]}: state {r["state"]}, drops {drops}, recorder {c["recorder_secs"]:.2f} s = {100*c["recorder_secs"]/r["duration_secs"]:.1f} % of one core over {r["duration_secs"]:.1f} s, emulators {c["emulator_secs"]:.2f} s')
PY
done
echo "inlet: $(cat $w/inlet.json)"
rm -rf "$w"
