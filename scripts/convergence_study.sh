#!/usr/bin/env bash
# The convergence study of docs/solver.md: tomo converge on elt_8lgs_narrow and
# elt_8lgs_wide, single and multi time-step (dt = 50 ms), with JSON, CSV and PNG plots in
# docs/figures/. Takes about ten minutes on 2 cores; PLOT_ONLY=1 redraws from the stored
# results. Extra arguments go to tomo converge.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh gnuplot-nox
cmake --preset release >/dev/null
cmake --build --preset release -j2 --target tomo >/dev/null
out=docs/figures
mkdir -p "$out"
for config in elt_8lgs_narrow elt_8lgs_wide; do
  for steps in single multi; do
    name=${config}_${steps}
    dt='[0.05]'
    [ "$steps" = single ] && dt='[]'
    [ -n "${PLOT_ONLY:-}" ] || build/release/bin/tomo converge "$config" --set "time_offsets.dt_s=$dt" --set "name=$name" \
      --frames 30 --burn-in 15 --cold-frames 2 --cold-iterations 30 --warm-max-fd 5 \
      --warm-max 8 --tolerance 1e-5 --out "$out/converge" --json "$@" > "$out/converge_$name.json"
    for kind in cold warm; do
      csv="$out/converge/${name}_$kind.csv"
      if [ "$kind" = cold ]; then
        x=2; title="cold start"; xl="iterations from x0 = 0"; series="fd jacobi none"
      else
        x=3; title="warm start"; xl="iterations per frame"
        series="fd,previous fd,advected jacobi,previous jacobi,advected none,previous none,advected"
      fi
      conv=$(python3 -c "import json; print(json.load(open('$out/converge_$name.json'))['converged_error_nm'])")
      gnuplot <<GP
set terminal png size 800,560 noenhanced
set output "$out/converge_${name}_$kind.png"
set datafile separator ","
set title "$name: $title (science error vs truth, piston removed)"
set xlabel "$xl"
set ylabel "rms error [nm]"
set logscale y
set key top right
set grid
conv = $conv
plot conv*1.01 with lines dt 2 lc rgb "black" title "converged + 1%", \
  for [p in "$series"] "< grep '^".p.",' $csv" using $x:$((x + 1)) with linespoints title p
GP
    done
  done
done
scripts/convergence_summary.py "$out" > "$out/converge_summary.md"
