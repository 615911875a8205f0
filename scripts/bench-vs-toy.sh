#!/usr/bin/env bash
# Camera paths per second, Lux Aurumque's core versus the original toy
# (lux-aurumque 0.1.0 from crates.io), on this machine, in one run.
#
# Both render the default gilded room at 640×480, 256 spp, 200 bins of 40 ps,
# brute-force estimator, on all cores. The toy's figure is its own "Render
# done" time (tracing only, without its PNG writing); ours is the wall time of
# render_unit over all 64×64 tiles. Rounds alternate the two so drift in the
# machine's speed hits both; the script prints each round, the medians and
# their ratio.
#
#   scripts/bench-vs-toy.sh [ROUNDS]      (default 3; about 2 minutes a round on 2 cores)
#
# With `process`, it times whole processes instead, start to exit: the toy
# (tracing and its PNG frames) against `lux render` of the same workload
# (--estimator brute --sampler independent: tracing and every output, EXRs,
# frames, steady image, render.json and the H.264 movie) and, beside it, the
# default `lux render` (NEE, Sobol) of the same size; LUX names the lux
# binary (default: target/release/lux, built). It prints each round, the
# load average before and after, the medians and the ratios.
#
#   scripts/bench-vs-toy.sh [ROUNDS] process   (about 5 minutes a round on 2 cores)
set -euo pipefail
rounds=${1:-3}
mode=${2:-core}
root=$(cd "$(dirname "$0")/.." && pwd)
toy_root="$root/target/toy"
toy="$toy_root/bin/lux-aurumque"
if [ ! -x "$toy" ]; then
  echo "installing the original toy (lux-aurumque 0.1.0) into $toy_root"
  cargo install --quiet --locked lux-aurumque@0.1.0 --root "$toy_root"
fi
if [ "$mode" = process ]; then
  lux=${LUX:-}
  if [ -z "$lux" ]; then
    cargo build --quiet --release -p lux-coordinator
    lux="$root/target/release/lux"
  fi
  work=$(mktemp -d)
  trap 'rm -rf "$work"' EXIT
  wall() { # COMMAND...: its wall time in seconds, output discarded
    local t0 t1; t0=$(date +%s.%N)
    "$@" >/dev/null 2>&1
    t1=$(date +%s.%N)
    echo "$t1 - $t0" | bc
  }
  echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
  for round in $(seq 1 "$rounds"); do
    toy_s=$(cd "$work" && wall "$toy"); rm -rf "$work/frames"
    brute_s=$(wall "$lux" render --estimator brute --sampler independent --quiet --out "$work/brute"); rm -rf "$work/brute"
    nee_s=$(wall "$lux" render --quiet --out "$work/nee"); rm -rf "$work/nee"
    echo "round $round: toy process $toy_s s, lux render brute $brute_s s, lux render NEE (default) $nee_s s"
    echo "$toy_s $brute_s $nee_s" >>"$work/log"
  done
  echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
  python3 - "$work/log" <<'PY'
import statistics, sys
rows = [[float(v) for v in line.split()] for line in open(sys.argv[1])]
toy, brute, nee = (statistics.median(col) for col in zip(*rows))
print(f"median process wall: toy {toy:.2f} s, lux render brute {brute:.2f} s, lux render NEE {nee:.2f} s")
print(f"ratio toy / lux brute: {toy / brute:.2f}x; toy / lux NEE: {toy / nee:.2f}x")
PY
  exit 0
fi
cargo build --quiet --release -p lux-common --example paths_per_second
ours="$root/target/release/examples/paths_per_second"
paths=$((640 * 480 * 256))
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

toy_rates=()
our_rates=()
for round in $(seq 1 "$rounds"); do
  secs=$(cd "$work" && "$toy" 2>&1 | sed -n 's/^Render done in \([0-9.]*\)s\./\1/p')
  rm -rf "$work/frames"
  toy_rate=$(python3 -c "print(f'{$paths / $secs / 1e6:.3f}')")
  our_rate=$("$ours" brute 256 1 independent | sed -n 's/^median: \([0-9.]*\) M paths\/s.*/\1/p')
  echo "round $round: toy ${toy_rate} M paths/s (${secs} s), lux ${our_rate} M paths/s"
  toy_rates+=("$toy_rate")
  our_rates+=("$our_rate")
done
python3 - "${toy_rates[*]}" "${our_rates[*]}" <<'PY'
import statistics, sys
toy = [float(x) for x in sys.argv[1].split()]
ours = [float(x) for x in sys.argv[2].split()]
t, o = statistics.median(toy), statistics.median(ours)
print(f"median: toy {t:.3f} M paths/s, lux {o:.3f} M paths/s, ratio {o / t:.2f}x")
PY
