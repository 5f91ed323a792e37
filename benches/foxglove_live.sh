#!/usr/bin/env bash
# The live view's cost: the 60 s full default set recorded under `graspdb serve`, once with
# the Foxglove server off (--no-foxglove), once on with no client, and once on with a
# client subscribed to every channel (tests/python/foxglove_subscriber.py). Prints per run
# the drops of every stream and the CPU seconds the session cost the recorder's threads
# (dev-*, writer), the Foxglove forwarding thread and the tokio workers (the WebSocket
# sends run there), sampled from /proc/<pid>/task/*/stat while the session runs.
#
#   benches/foxglove_live.sh [BINARY] [SECONDS]
#
# Needs `pip install websockets` and a release binary (default target/release/graspdb).
set -euo pipefail
cd "$(dirname "$0")/.."

bin=${1:-target/release/graspdb}
secs=${2:-60}
token="foxglove-bench-token-0123456789"
free_port() { python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1]); s.close()'; }

# Samples the CPU of every thread of process $1 every 0.2 s until the file $2 exists, and
# prints the CPU seconds each thread group used meanwhile (a thread's last reading counts:
# the session's threads end with it).
cpu_sampler() {
    python3 - "$1" "$2" <<'PY'
import json, os, sys, time
pid, stop = sys.argv[1], sys.argv[2]
first, last, names = {}, {}, {}
def sample():
    base = f"/proc/{pid}/task"
    for t in os.listdir(base):
        try:
            stat = open(f"{base}/{t}/stat").read()
        except OSError:
            continue
        name = stat[stat.index("(") + 1:stat.rindex(")")]
        f = stat[stat.rindex(")") + 1:].split()
        ticks = int(f[11]) + int(f[12])
        first.setdefault(t, ticks)
        last[t] = ticks
        names[t] = name
while not os.path.exists(stop):
    sample()
    time.sleep(0.2)
groups = {"recorder": 0.0, "foxglove": 0.0, "tokio": 0.0, "other": 0.0}
for t, ticks in last.items():
    name = names[t]
    used = (ticks - first[t]) / 100
    if name.startswith("dev-") or name == "writer":
        groups["recorder"] += used
    elif name == "foxglove":
        groups["foxglove"] += used
    elif name.startswith("tokio"):
        groups["tokio"] += used
    else:
        groups["other"] += used
print(json.dumps({k: round(v, 2) for k, v in groups.items()}))
PY
}

run() {
    local mode=$1 work port fox pid sub=""
    work=$(mktemp -d)
    port=$(free_port)
    fox=$(free_port)
    local flags=(--foxglove-listen "127.0.0.1:$fox")
    [ "$mode" = off ] && flags=(--no-foxglove)
    "$bin" --data-dir "$work/data" serve --listen "127.0.0.1:$port" --token "$token" "${flags[@]}" > "$work/serve.log" 2>&1 &
    pid=$!
    for _ in $(seq 1 100); do curl -fs "http://127.0.0.1:$port/healthz" >/dev/null 2>&1 && break; sleep 0.1; done
    local auth=(-H "Authorization: Bearer $token" -H "Content-Type: application/json")
    curl -fs "${auth[@]}" -d '{"name": "bench", "task": "live view cost"}' "http://127.0.0.1:$port/api/v1/scenarios" >/dev/null
    curl -fs "${auth[@]}" -d '{"code": "b01"}' "http://127.0.0.1:$port/api/v1/subjects" >/dev/null
    if [ "$mode" = subscribed ]; then
        python3 tests/python/foxglove_subscriber.py "127.0.0.1:$fox" $((secs + 10)) > "$work/sub.json" &
        sub=$!
        sleep 1
    fi
    local id state
    cpu_sampler "$pid" "$work/stop" > "$work/cpu.json" &
    local sampler=$!
    id=$(curl -fs "${auth[@]}" -d "{\"scenario\": \"bench\", \"subject\": \"b01\", \"duration_secs\": $secs}" \
        "http://127.0.0.1:$port/api/v1/sessions" | python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])')
    for _ in $(seq 1 $((secs * 10 + 300))); do
        state=$(curl -fs "${auth[@]}" "http://127.0.0.1:$port/api/v1/sessions/$id" | python3 -c 'import json,sys; print(json.load(sys.stdin)["state"])')
        [ "$state" != recording ] && break
        sleep 0.1
    done
    touch "$work/stop"
    wait "$sampler"
    curl -fs "${auth[@]}" "http://127.0.0.1:$port/api/v1/sessions/$id" > "$work/session.json"
    [ -n "$sub" ] && wait "$sub"
    python3 - "$mode" "$secs" "$work/cpu.json" "$work/session.json" "$work/sub.json" <<'PY'
import json, os, sys
mode, secs = sys.argv[1], float(sys.argv[2])
cost = json.load(open(sys.argv[3]))
s = json.load(open(sys.argv[4]))
drops = {st["topic"]: st["drops"] for st in s["streams"] if st.get("drops")}
line = f"{mode:<11} state {s['state']}, drops {drops or 0}; CPU s over {secs:.0f} s: " + ", ".join(f"{k} {v}" for k, v in cost.items())
line += f"  (recorder {100 * cost['recorder'] / secs:.1f} % of one core)"
if os.path.exists(sys.argv[5]) and os.path.getsize(sys.argv[5]):
    r = json.load(open(sys.argv[5]))
    line += f"; client received {r['messages']} messages, {r['bytes'] / 1e6:.1f} MB"
print(line)
PY
    kill -TERM "$pid"
    wait "$pid" 2>/dev/null || true
    rm -rf "$work"
}

for mode in off on subscribed; do
    run "$mode"
done
