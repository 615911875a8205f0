#!/usr/bin/env bash
# The fixed cost of `lux render`: process wall time minus the time spent in
# the tracer (render_unit), at 160 × 120 × 64 spp (200 bins, the gilded room).
# Usage: scripts/bench-local-overhead.sh RUNS LUX [LUX_BEFORE]
# VIDEO=1 keeps the movie (the default `--movie h264`) instead of --no-video.
# With two binaries the runs alternate (after, before, after, …) so both see
# the same machine load. Each binary's tracer time comes from its summary
# ("of which N s in the tracer"), and its overhead is its median wall time
# minus its median tracer time; a binary that prints none (older than
# 2026-12-16) is charged the newer one's (the same job, the same samples).
set -euo pipefail
runs=${1:-3}; lux=$2; before=${3:-}
args=(--width 160 --height 120 --spp 64)
[ "${VIDEO:-0}" = 1 ] || args+=(--no-video)
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
one() { # BIN LABEL
  rm -rf "$tmp/out"
  local t0 t1; t0=$(date +%s.%N)
  /usr/bin/time -f "%U %S" -o "$tmp/cpu" "$1" render "${args[@]}" --out "$tmp/out" 2>"$tmp/err" >/dev/null
  t1=$(date +%s.%N)
  local tracer; tracer=$(grep -o 'of which [0-9.]* s' "$tmp/err" | awk '{print $3}' || true)
  read -r u s <"$tmp/cpu"
  echo "$2 wall $(echo "$t1 - $t0" | bc) cpu $(echo "$u + $s" | bc) tracer ${tracer:-none}"
}
for i in $(seq "$runs"); do
  one "$lux" after
  if [ -n "$before" ]; then one "$before" before; fi
done | tee "$tmp/log"
med() { sort -n | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
after_tr=$(awk '$1=="after"{print $7}' "$tmp/log" | med)
for who in after before; do
  grep -q "^$who" "$tmp/log" || continue
  tr=$after_tr
  if ! grep -q "^$who .* tracer none" "$tmp/log"; then tr=$(awk -v w=$who '$1==w{print $7}' "$tmp/log" | med); fi
  w=$(awk -v w=$who '$1==w{print $3}' "$tmp/log" | med)
  c=$(awk -v w=$who '$1==w{print $5}' "$tmp/log" | med)
  echo "$who: median wall $w s, cpu $c s, tracer $tr s, overhead $(echo "$w - $tr" | bc) s = $(echo "scale=1; 100 * ($w - $tr) / $w" | bc) % of the wall time"
done
