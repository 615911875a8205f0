#!/usr/bin/env bash
# Runs each fuzz target (fuzz/fuzz_targets) for a bounded time and prints,
# per target, the executions libFuzzer ran and the crashes it found.
#
#   scripts/fuzz.sh [SECONDS_PER_TARGET] [TARGET...]     (default 120 s, all targets)
#
# Installs cargo-fuzz if it is missing. cargo-fuzz needs nightly features;
# on a stable toolchain RUSTC_BOOTSTRAP=1 unlocks them. The corpus grows in
# fuzz/corpus/TARGET (seeded from fuzz/seeds/TARGET, plus two chunks written
# by the write_chunk example); crashing inputs land in fuzz/artifacts/TARGET.
# Exits non-zero if any target crashed.
set -euo pipefail
cd "$(dirname "$0")/.."

seconds=${1:-120}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(scene chunk mesh_obj mesh_ply mitsuba_xml)

export RUSTC_BOOTSTRAP=1
if ! cargo fuzz --version >/dev/null 2>&1; then
    cargo install cargo-fuzz --locked
fi

for t in "${targets[@]}"; do
    mkdir -p "fuzz/corpus/$t" "fuzz/artifacts/$t"
    cp -n fuzz/seeds/"$t"/* "fuzz/corpus/$t/" 2>/dev/null || true
done
if [[ " ${targets[*]} " == *" chunk "* ]]; then
    cargo run --quiet -p lux-common --example write_chunk -- fuzz/corpus/chunk/seed-full.exr >/dev/null
    cargo run --quiet -p lux-common --example write_chunk -- fuzz/corpus/chunk/seed-small.exr small >/dev/null
fi

failed=0
summary=()
for t in "${targets[@]}"; do
    log="fuzz/artifacts/$t/last-run.log"
    dict=()
    [ -f "fuzz/$t.dict" ] && dict=("-dict=fuzz/$t.dict")
    before=$(find "fuzz/artifacts/$t" -type f \( -name 'crash-*' -o -name 'oom-*' -o -name 'timeout-*' \) | wc -l)
    set +e
    cargo fuzz run "$t" "fuzz/corpus/$t" -- \
        -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 "${dict[@]}" \
        >"$log" 2>&1
    rc=$?
    set -e
    after=$(find "fuzz/artifacts/$t" -type f \( -name 'crash-*' -o -name 'oom-*' -o -name 'timeout-*' \) | wc -l)
    execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1)
    if [ -z "$execs" ]; then
        # A crash stops libFuzzer before its final stats; take the last status line.
        execs=$(grep -o '^#[0-9]*' "$log" | tail -1 | tr -d '#')
    fi
    corpus=$(find "fuzz/corpus/$t" -type f | wc -l)
    crashes=$((after - before))
    line="$t: ${seconds}s, executions ${execs:-?}, corpus $corpus files, crashes $crashes (exit $rc), log $log"
    summary+=("$line")
    if [ "$rc" -ne 0 ] || [ "$crashes" -ne 0 ]; then
        failed=1
        grep -m5 -E 'panicked|ERROR: libFuzzer|SUMMARY|Test unit written' "$log" || true
    fi
done
printf '%s\n' "${summary[@]}"
exit "$failed"
