#!/usr/bin/env bash
# Bounded memory: a coordinator and one worker render 1920×1080 × 1000 bins
# (a dense f32 RGB volume of 1920·1080·1000·12 B = 24.9 GB, more than this
# 24 GB machine's RAM) at 1 sample per pixel, with half-float EXR outputs.
# Prints wall time, each process's peak RSS (VmHWM) and the disk used.
#
#   scripts/bench-memory.sh [WIDTH HEIGHT BINS SPP]    (defaults 1920 1080 1000 1)
set -euo pipefail
width=${1:-1920} height=${2:-1080} bins=${3:-1000} spp=${4:-1}
root=$(cd "$(dirname "$0")/.." && pwd)
cargo build --quiet --release -p lux-coordinator
lux="$root/target/release/lux"
work=$(mktemp -d "${TMPDIR:-/tmp}/lux-bench-memory.XXXXXX")
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
url="http://127.0.0.1:$port"
cleanup() { kill "${worker:-}" "${coordinator:-}" 2>/dev/null || true; wait 2>/dev/null || true; rm -rf "$work"; }
trap cleanup EXIT

LUX_LOG=warn "$lux" serve --listen "127.0.0.1:$port" --data "$work/data" --exr-half 2> "$work/coordinator.log" &
coordinator=$!
until curl -sf "$url/healthz" > /dev/null; do sleep 0.1; done
LUX_LOG=warn "$lux" worker --coordinator "$url" 2> "$work/worker.log" &
worker=$!
start=$(date +%s.%N)
job=$("$lux" submit --coordinator "$url" --width "$width" --height "$height" --bins "$bins" --spp "$spp")
echo "job $job: ${width}×${height} × $bins bins at $spp spp"
"$lux" wait "$job" --coordinator "$url" 2>&1 | tail -1
end=$(date +%s.%N)
peak() { awk '/VmHWM/ { printf "%.0f MiB", $2 / 1024 }' "/proc/$1/status"; }
echo "wall time: $(python3 -c "print(f'{$end - $start:.0f} s')")"
echo "coordinator peak RSS: $(peak "$coordinator")"
echo "worker peak RSS: $(peak "$worker")"
echo "disk: accumulators $(du -sh "$work/data/jobs/$job/acc" | cut -f1), outputs $(du -sh "$work/data/jobs/$job/out" | cut -f1)"
echo "dense f32 volume would be: $(python3 -c "print(f'{$width*$height*$bins*12/1e9:.1f} GB')")"
