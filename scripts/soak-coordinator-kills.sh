#!/usr/bin/env bash
# SIGKILL the coordinator at KILLS seeded random points of a 384-unit render
# (restarting it on the same data directory each time, two workers running
# throughout) and check the final volume equals the uninterrupted render
# (1e-6 relative: the same sums added in another order) with every unit
# merged exactly once. Prints each kill with the units merged on disk at
# that moment, then the summary. The full log is kept in $TMPDIR.
#
#   scripts/soak-coordinator-kills.sh [KILLS=20] [SEED=20261213]
set -euo pipefail
cd "$(dirname "$0")/.."
kills="${1:-20}"
seed="${2:-20261213}"
log=$(mktemp "${TMPDIR:-/tmp}/lux-soak.XXXXXX.log")
set +e
LUX_SOAK_KILLS="$kills" LUX_SOAK_SEED="$seed" \
  cargo test -p lux-coordinator --test cli -- --ignored --exact faults::soak_coordinator_kills --nocapture >"$log" 2>&1
status=$?
set -e
grep -E '^(kill [0-9]+/|SOAK PASSED|thread .* panicked)' "$log" || true
if [ "$status" -ne 0 ]; then
  echo "soak FAILED (exit $status); full log: $log" >&2
  exit "$status"
fi
echo "full log: $log"
