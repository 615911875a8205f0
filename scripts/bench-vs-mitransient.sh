#!/usr/bin/env bash
# Camera paths per second and error at equal time, `lux render` against
# mitransient 1.3.1 (Mitsuba 3.9.1, llvm_ad_rgb, its transient_path
# integrator: NEE + MIS), on the gilded room with rectangle walls, in one run.
#
#   scripts/bench-vs-mitransient.sh [ROUNDS]        (default 3)
#
# Environment: SIZES (default "64x48 160x120"), SPPS_64x48 (default
# "16 64 256 1024"), SPPS_160x120 (default "16 64 256 1024"), REF_SPP_64x48
# (default 8192), REF_SPP_160x120 (default 8192), LUX_ESTIMATORS (default
# "nee connect": lux runs with each; the nee runs are labelled "lux", the
# others "lux-ESTIMATOR").
#
# Installs mitsuba and mitransient from PyPI into target/mitransient-venv and
# Debian's libLLVM 19 (Dr.Jit needs LLVM ≥ 15; Debian's 15 aborts compiling
# Mitsuba's kernels) under target/llvm. The reference of each size is lux with
# the independent sampler and seeds of its own (two halves, whose difference
# estimates the reference's noise, which the errors have subtracted); no
# measured run is part of it. Each round runs every spp with both renderers,
# alternating which goes first. Tracing time: lux's render_seconds
# (render.json), mitransient's mi.render (JIT compilation included, Python
# start-up and scene loading not); process time: the whole command, outputs
# included. The scene and the pulse conversion are in bench_vs_mitransient.py.
# Writes target/bench-vs-mitransient/runs.jsonl (every run), table.md (the
# README's tables) and plot.png (error against tracing time, paths/s).
set -euo pipefail
rounds=${1:-3}
root=$(cd "$(dirname "$0")/.." && pwd)
venv="$root/target/mitransient-venv"
llvm="$root/target/llvm"
helper="$root/scripts/bench_vs_mitransient.py"
work="$root/target/bench-vs-mitransient"
mkdir -p "$work"

if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -m pip show --quiet mitransient mitsuba openexr matplotlib >/dev/null 2>&1; then
  echo "installing mitsuba 3.9.1 and mitransient 1.3.1 into $venv"
  python3 -m venv --clear "$venv" # --clear: see scripts/api-conformance.sh
  "$venv/bin/python" -m pip install --quiet mitsuba==3.9.1 mitransient==1.3.1 numpy openexr matplotlib
fi
export DRJIT_LIBLLVM_PATH="$llvm/root/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1"
if [ ! -f "$DRJIT_LIBLLVM_PATH" ]; then
  echo "fetching Debian's libllvm19 into $llvm"
  mkdir -p "$llvm"
  apt-get update -qq
  (cd "$llvm" && apt-get download libllvm19 && dpkg -x libllvm19_*.deb root)
fi
cargo build --quiet --release -p lux-coordinator
lux="$root/target/release/lux"
py="$venv/bin/python"
"$py" "$helper" scene "$work"

runs="$work/runs.jsonl"
: >"$runs"
now() { date +%s.%N; }

lux_run() { # W H SPP SEED SAMPLER OUT_NPY [ESTIMATOR] -> prints render_seconds and process seconds
  local out="$work/lux-out"
  rm -rf "$out"
  local t0 t1
  t0=$(now)
  "$lux" render --scene "$work/room.json" --width "$1" --height "$2" --spp "$3" --seed "$4" --sampler "$5" \
    --estimator "${7:-nee}" --out "$out" --no-video --quiet >/dev/null 2>>"$work/lux.log"
  t1=$(now)
  "$py" "$helper" lux-volume "$out" "$6"
  local trace
  trace=$("$py" -c "import json; print(json.load(open('$out/render.json'))['timings']['render_seconds'])")
  echo "$trace $(python3 -c "print($t1 - $t0)")"
}

mit_run() { # W H SPP OUT_BASE -> prints tracing and process seconds (the numpy pulse conversion left out)
  local t0 t1
  t0=$(now)
  "$py" "$helper" mitransient "$work/room.xml" "$1" "$2" "$3" "$4" >/dev/null
  t1=$(now)
  "$py" -c "import json; r = json.load(open('$4.json')); print(r['trace_s'], $t1 - $t0 - r['postprocess_s'])"
}

for size in ${SIZES:-64x48 160x120}; do
  w=${size%x*}
  h=${size#*x}
  spps_var="SPPS_$size"
  ref_var="REF_SPP_$size"
  default_spps="16 64 256 1024"
  default_ref=8192
  spps=${!spps_var:-$default_spps}
  ref_spp=${!ref_var:-$default_ref}
  ref="$work/ref-$size"
  if [ ! -f "$ref.npy" ] || [ "$(cat "$ref.spp" 2>/dev/null)" != "$ref_spp" ]; then
    echo "$size: reference, lux independent sampler, 2 × $((ref_spp / 2)) spp"
    lux_run "$w" "$h" $((ref_spp / 2)) 1001 independent "$work/ref-a.npy" >/dev/null
    lux_run "$w" "$h" $((ref_spp / 2)) 1002 independent "$work/ref-b.npy" >/dev/null
    "$py" "$helper" reference "$work/ref-a.npy" "$work/ref-b.npy" "$w" "$h" "$ref"
    echo "$ref_spp" >"$ref.spp"
    rm -f "$work/ref-a.npy" "$work/ref-b.npy"
  fi
  for round in $(seq 1 "$rounds"); do
    for spp in $spps; do
      luxes=""
      for estimator in ${LUX_ESTIMATORS:-nee connect}; do
        if [ "$estimator" = nee ]; then luxes="$luxes lux"; else luxes="$luxes lux-$estimator"; fi
      done
      order="$luxes mitransient"
      if [ $(((round + spp) % 2)) = 1 ]; then order="mitransient $luxes"; fi
      for renderer in $order; do
        case "$renderer" in
          lux) read -r trace process < <(lux_run "$w" "$h" "$spp" 1 sobol "$work/run.npy" nee) ;;
          lux-*) read -r trace process < <(lux_run "$w" "$h" "$spp" 1 sobol "$work/run.npy" "${renderer#lux-}") ;;
          *) read -r trace process < <(mit_run "$w" "$h" "$spp" "$work/run") ;;
        esac
        errs=$("$py" "$helper" errors "$ref.npy" "$work/run.npy" "$w" "$h")
        echo "{\"renderer\": \"$renderer\", \"width\": $w, \"height\": $h, \"spp\": $spp, \"round\": $round, \"trace_s\": $trace, \"process_s\": $process, \"errors\": $errs}" | tee -a "$runs"
      done
    done
  done
done
# Dr.Jit's LLVM back end traces wavefronts as wide as the CPU's vectors
# (16 lanes with AVX-512), lux one path per thread: the ratios depend on it.
cpu="$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores, $(grep -qw avx512f /proc/cpuinfo && echo AVX-512 || (grep -qw avx2 /proc/cpuinfo && echo 'AVX2, no AVX-512' || echo 'no AVX2'))"
{ echo "CPU: $cpu"; echo; "$py" "$helper" compare "$runs"; } | tee "$work/table.md"
"$py" "$helper" plot "$runs" "$work/plot.png"
