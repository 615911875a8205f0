#!/usr/bin/env bash
# Checks from outside that the served API conforms to its OpenAPI document:
# schemathesis (property-based, every check) against a real `lux serve` with
# a bearer token. Exits non-zero on any failure and prints a summary.
#
#   scripts/api-conformance.sh [LUX_BINARY]
#
# LUX_BINARY (or $LUX_BIN) defaults to target/release/lux, built from these sources.
# The document tested is the one the server serves at /v1/openapi.json; set
# LUX_OPENAPI=coordinator/openapi.json to test the repository's file against
# a binary built from other sources with the same API (the script says so).
# The budget is fixed (seed, examples per operation) so a run is repeatable
# and takes about two minutes on two busy cores (more when they are
# busier); LUX_CONFORMANCE_EXAMPLES and LUX_CONFORMANCE_SEED change it.
# Generated jobs are never rendered (no worker runs), so the data directory
# holds only their small job records (under 10 MB).
#
# Failures it found and the server now avoids (each has a regression test):
# a worker name counted in bytes rather than characters; job creation
# probing every accumulator path under the registry's write lock (slow
# enough to trip the 10 s response-time check); JSON arrays read as
# objects (serde's derive reads a struct from an array of its fields).
set -euo pipefail

# Paths given by the caller are theirs, relative to where they ran this.
lux=${1:-${LUX_BIN:-}}
[ -z "$lux" ] || lux=$(realpath "$lux")
openapi=${LUX_OPENAPI:-}
[ -z "$openapi" ] || openapi=$(realpath "$openapi")
cd "$(dirname "$0")/.."
lux=${lux:-target/release/lux}

schemathesis_version=4.32.5
examples=${LUX_CONFORMANCE_EXAMPLES:-100}
seed=${LUX_CONFORMANCE_SEED:-20261216}

if [ "$lux" = target/release/lux ]; then
  # The default binary is built from these sources every time (a no-op when
  # it is up to date): an old build would be checked against a new document.
  echo "== building $lux"
  cargo build --release -p lux-coordinator --bin lux
elif [ ! -x "$lux" ]; then
  echo "no lux binary at $lux" >&2
  exit 1
fi

venv=target/schemathesis-venv
if ! "$venv/bin/schemathesis" --version 2> /dev/null | grep -q "version $schemathesis_version\$"; then
  echo "== installing schemathesis $schemathesis_version into $venv"
  # --clear and `python -m pip`: a venv made under another checkout's path
  # (a moved or copied target/) has scripts whose #! lines name that path.
  python3 -m venv --clear "$venv"
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "schemathesis==$schemathesis_version"
fi
py=$venv/bin/python

work=$(mktemp -d)
# The run's report and the server's log stay for reading after the run.
reports=target/api-conformance
mkdir -p "$reports"
rm -f "$reports/report.json" "$reports/serve.log"
server=
tester=
cleanup() {
  if [ -n "$tester" ]; then
    kill "$tester" 2> /dev/null || true
    wait "$tester" 2> /dev/null || true
  fi
  if [ -n "$server" ]; then
    # SIGTERM lets it finish requests in flight; a job creation can take
    # long, so it gets 5 s before SIGKILL.
    kill "$server" 2> /dev/null || true
    for _ in $(seq 50); do
      kill -0 "$server" 2> /dev/null || break
      sleep 0.1
    done
    kill -KILL "$server" 2> /dev/null || true
    wait "$server" 2> /dev/null || true
  fi
  cp "$work/serve.log" "$reports/serve.log" 2> /dev/null || true
  rm -rf "$work"
}
trap cleanup EXIT
# A signal ends the script through exit, so the EXIT trap runs.
trap 'exit 130' INT TERM

port=$("$py" -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
token=$("$py" -c 'import secrets; print(secrets.token_hex(16))')
base=http://127.0.0.1:$port

echo "== lux serve on $base ($lux)"
"$lux" serve --listen "127.0.0.1:$port" --data "$work/data" --token "$token" > "$work/serve.log" 2>&1 &
server=$!
if ! "$py" - "$base/healthz" << 'EOF'; then
import sys, time, urllib.request
for _ in range(300):
    try:
        urllib.request.urlopen(sys.argv[1], timeout=1).read()
        sys.exit(0)
    except OSError:
        time.sleep(0.1)
sys.exit(1)
EOF
  echo "lux serve did not answer /healthz within 30 s; its log:" >&2
  cat "$work/serve.log" >&2
  exit 1
fi

schema=$base/v1/openapi.json
if [ -n "$openapi" ]; then
  schema=$openapi
  echo "== testing $schema (LUX_OPENAPI), not the document this binary serves"
fi

echo "== schemathesis $schemathesis_version: --checks all, seed $seed, $examples examples per operation"
status=0
# The configuration file holds what the schema cannot say (see its comments).
# It runs in the temporary directory, where it leaves its .schemathesis cache.
root=$PWD
# In the background, so a signal reaches the traps at once (bash runs them
# only after a foreground command ends); cleanup stops it.
(cd "$work" && exec "$root/$venv/bin/schemathesis" --config-file "$root/scripts/schemathesis.toml" run "$schema" \
  --url "$base" --checks all -H "Authorization: Bearer $token" \
  --seed "$seed" --max-examples "$examples" --workers 1 \
  --generation-database none --request-timeout 30 --no-color \
  --report json --report-json-path "$root/$reports/report.json") &
tester=$!
wait "$tester" || status=$?
tester=

if ! kill -0 "$server" 2> /dev/null; then
  echo "lux serve exited during the run; its log:" >&2
  tail -50 "$work/serve.log" >&2
  status=1
fi

echo
echo "== summary"
"$py" - "$reports/report.json" "$status" << 'EOF' || true
import json, sys
path, status = sys.argv[1], int(sys.argv[2])
try:
    with open(path) as f:
        report = json.load(f)
except (OSError, ValueError) as e:
    print(f"no run report ({e})")
    sys.exit(0)
ops = report["operations"]
print(f"operations tested: {ops['tested']} of {ops['total']} (errored {ops['errored']}, skipped {ops['skipped']})")
print("checks: all (--checks all)")
print("phases: " + ", ".join(f"{name} {p['status']}" for name, p in report["phases"].items()))
cases = report["test_cases"]
print(f"test cases: {cases['generated']} generated, {cases['unique_failures']} unique failures, {len(report['errors'])} errors")
for f in report["failures"]:
    for op in f["operations"]:
        print(f"  FAIL {f['code']} {f['title']} ({f['count']}): {op}")
for e in report["errors"]:
    print(f"  ERROR {json.dumps(e)[:300]}")
print(f"schemathesis exit status: {status}")
EOF
echo "data directory after the run: $(du -sh "$work/data" | cut -f1)"
exit "$status"
