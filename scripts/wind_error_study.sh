#!/usr/bin/env bash
# k_SR of the multi time-step model against a wind error, sampled every 1 m/s where it crosses
# 1 (docs/moao.md, "With the paper's elongated LGS spots"): for each case, one `tomo moao` run
# (dt = 50 ms, one previous step) per error across (e_perp) and along (e_par) every layer's
# wind, with the study's burn-in.
# Writes $OUT/wind_errors_$CASE.json per case (one record per run, with its command).
# Environment (defaults in brackets):
#   TOMO     the tomo program [build/release/bin/tomo, built if missing]
#   CASES    presets ["elt_8lgs_wide"]
#   PERP     e_perp, m/s ["-7 -6 -5 5 6 7"];  PAR  e_par, m/s ["-6 -5 -4 6 7 8"] (empty: none)
#   FRAMES   [400];  BURN_IN [1600];  THREADS [2];  ITERATIONS  per frame (scripts/study_iterations.sh)
#   OUT      the folder written [docs/figures/moao_elongated]
# 45-200 s per run on 2 cores (elt_8lgs_wide, 2026-12-18): 12 runs, 10-25 min per case.
set -euo pipefail
cd "$(dirname "$0")/.."
CASES=${CASES:-"elt_8lgs_wide"}
PERP=${PERP-"-7 -6 -5 5 6 7"}
PAR=${PAR-"-6 -5 -4 6 7 8"}
FRAMES=${FRAMES:-400}
BURN_IN=${BURN_IN:-1600}
THREADS=${THREADS:-2}
out=${OUT:-docs/figures/moao_elongated}
mkdir -p "$out"
scripts/setup.sh python3-matplotlib
PYTHON=$(scripts/python.sh)
TOMO=$(scripts/tomo_program.sh)
for c in $CASES; do
  tmp=$(mktemp)
  for axis in perpendicular parallel; do
    errors=$PERP
    [ "$axis" = parallel ] && errors=$PAR
    for e in $errors; do
      args=(--set 'time_offsets={dt_s: [0.05]}' --frames "$FRAMES" --burn-in "$BURN_IN"
        --iterations "$(scripts/study_iterations.sh "$c")" --threads "$THREADS" --json "--wind-error-$axis" "$e")
      echo "wind_error_study: $c, e_$axis $e m/s" >&2
      "$TOMO" moao "$c" "${args[@]}" |
        "$PYTHON" scripts/plot.py json-record --set case="$c" --set error="$axis" \
          --set-json e_ms="$e" --set command="tomo moao $c --set 'time_offsets={dt_s: [0.05]}' ${args[*]:2}" \
          --drop directions --drop resolved_config >>"$tmp"
    done
  done
  "$PYTHON" scripts/plot.py json-collect "$tmp" >"$out/wind_errors_$c.json"
  rm -f "$tmp"
  echo "wind_error_study: wrote $out/wind_errors_$c.json" >&2
done
