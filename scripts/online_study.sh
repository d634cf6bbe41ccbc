#!/usr/bin/env bash
# tomo moao --online (docs/moao.md, "The on-line model"): single time-step, multi time-step with
# the true model, and multi time-step with the model the estimator thread gives it as it runs
# (from no wind), on the same telemetry.
# Writes $OUT/online_runs.json (one record per case).
# Environment (defaults in brackets):
#   TOMO   the tomo program [build/release/bin/tomo, built if missing]
#   CASES  ["raven elt_8lgs_narrow elt_8lgs_wide"];  THREADS [2]
#   OUT    the folder written [docs/figures/online]
# The ELT cases: 1600 frames (two 1 s windows of the estimator) before 400 evaluated, about
# 4 min each on 2 cores; RAVEN: 1500 frames (three 2 s windows, longer delays for its slow
# layers on 0.8 m nodes) before 500, about 25 s.
set -euo pipefail
cd "$(dirname "$0")/.."
CASES=${CASES:-"raven elt_8lgs_narrow elt_8lgs_wide"}
THREADS=${THREADS:-2}
out=${OUT:-docs/figures/online}
mkdir -p "$out"
scripts/setup.sh python3-matplotlib
PYTHON=$(scripts/python.sh)
TOMO=$(scripts/tomo_program.sh)
tmp=$(mktemp)
trap 'rm -f "$tmp"' EXIT
for c in $CASES; do
  echo "online_study: $c" >&2
  if [ "$c" = raven ]; then
    args=(--frames 500 --burn-in 1500 --online-window-s 2 --online-delays-ms 40,100,200,400)
  else
    args=(--frames 400 --burn-in 1600)
  fi
  "$TOMO" moao "$c" --json --threads "$THREADS" --online "${args[@]}" |
    "$PYTHON" scripts/plot.py json-record --set case="$c" --drop directions --drop resolved_config
done >"$tmp"
"$PYTHON" scripts/plot.py json-collect "$tmp" >"$out/online_runs.json"
echo "online_study: wrote $out/online_runs.json" >&2
