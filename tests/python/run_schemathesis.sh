#!/usr/bin/env bash
# Property-based API test: schemathesis against schema/openapi.json and a live
# `graspdb serve` on a free loopback port, a temporary data directory and a known token.
# Bounded: --max-examples per operation and --max-time for the whole run.
#
#   tests/python/run_schemathesis.sh [BINARY] [MAX_EXAMPLES] [MAX_TIME_SECS] [CHECKS]
#
# Needs `pip install schemathesis` and a built binary (default target/release/graspdb).
# CHECKS defaults to all. Exits non-zero on any failure (a 5xx, a response that breaks the
# schema, an undocumented status, ...).
set -euo pipefail
cd "$(dirname "$0")/../.."

bin=${1:-target/release/graspdb}
max_examples=${2:-40}
max_time=${3:-240}
checks=${4:-all}
token="schemathesis-token-0123456789"
work=$(mktemp -d)
port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1]); s.close()')

"$bin" --data-dir "$work/data" serve --listen "127.0.0.1:$port" --token "$token" > "$work/serve.log" 2>&1 &
pid=$!
cleanup() {
    kill -TERM "$pid" 2>/dev/null || true
    wait "$pid" 2>/dev/null || true
    rm -rf "$work"
}
trap cleanup EXIT

for _ in $(seq 1 100); do
    curl -fs "http://127.0.0.1:$port/healthz" >/dev/null 2>&1 && break
    sleep 0.1
done
curl -fs "http://127.0.0.1:$port/healthz" >/dev/null || { cat "$work/serve.log"; echo "server did not start" >&2; exit 1; }

# Something to find: one scenario, one subject, one short finished session.
auth=(-H "Authorization: Bearer $token" -H "Content-Type: application/json")
curl -fs "${auth[@]}" -d '{"name": "demo", "task": "take the mug"}' "http://127.0.0.1:$port/api/v1/scenarios" >/dev/null
curl -fs "${auth[@]}" -d '{"code": "s01"}' "http://127.0.0.1:$port/api/v1/subjects" >/dev/null
curl -fs "${auth[@]}" -d '{"scenario": "demo", "subject": "s01", "duration_secs": 1}' "http://127.0.0.1:$port/api/v1/sessions" >/dev/null
sleep 2

# positive_data_acceptance is left out: a schema-valid body can still be unusable, and
# the schema cannot say so — a correspondence CSV that does not parse, points_csv and
# session both given (POST /calibrations), or a job kind's own parameters (POST /jobs).
# Those answer 422 by design; tests/api_calibrations.rs and tests/api_jobs.rs check them.
# `/live` is an endless event stream while a session records: not a request/response
# operation, so it is left to tests/api_e2e.rs.
status=0
schemathesis run schema/openapi.json \
    --url "http://127.0.0.1:$port" \
    -H "Authorization: Bearer $token" \
    --checks "$checks" \
    --exclude-checks positive_data_acceptance \
    --max-examples "$max_examples" \
    --max-time "$max_time" \
    --request-timeout 20 \
    --exclude-path-regex '/live$' \
    --seed 20261213 \
    --workers 2 \
    --suppress-health-check all \
    --report junit --report-dir "$work/report" || status=$?

if [ "$status" -ne 0 ]; then
    echo "--- server log (last 50 lines)"
    tail -n 50 "$work/serve.log"
fi
if grep -q "status=5\|panicked" "$work/serve.log"; then
    echo "the server logged a 5xx or a panic:" >&2
    grep "status=5\|panicked" "$work/serve.log" | head >&2
    status=1
fi
exit "$status"
