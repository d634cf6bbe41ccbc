#!/usr/bin/env bash
# k_SR against dt with boiling turbulence, and the dt chosen from the data (docs/moao.md,
# "Boiling turbulence and dt from the data"):
#   - tomo wind on frozen and on boiling telemetry: each layer's fitted decay rate and the dt
#     that choose_time_step takes from them (estimation/wind.hpp);
#   - tomo moao (single against multi time-step, one past step) at every dt of DTS, frozen and
#     boiling;
#   - tomo moao --dt-from-estimate, frozen and boiling: the multi time-step model's dt from the
#     estimator's decays on another realisation of the same atmosphere, with one past step
#     (the presets') and with up to MAX_STEPS chosen from the estimated winds.
# Writes $OUT/boiling_study.json (one record per run), boiling_tables.md and boiling_study.png.
# Environment (defaults in brackets):
#   TOMO     the tomo program [build/release/bin/tomo, built if missing]
#   CASES    presets ["raven"];  BOILING  the boiling models beside frozen ["paper 1 10"]
#            (the paper's rates, and e-folding times of 1 and 10 s)
#   FRAMES   evaluated frames [400];  BURN_IN  frames before them [400]
#   DTS      dt, s ["0.02 0.04 0.06 0.1 0.2"];  THREADS  [0: all]
#   MAX_STEPS  the most past steps --dt-max-steps may choose [3]
#   OUT      the folder written [docs/figures/boiling]
#   PLOT_ONLY=1  tables and plot from the JSON already written
# On RAVEN on 2 cores: 1 s per frozen run, 12-14 s per boiling one (30 s at the 10 s e-folding
# time), about 7 minutes in all.
set -euo pipefail
cd "$(dirname "$0")/.."

CASES=${CASES:-raven}
BOILING=${BOILING:-"paper 1 10"}
FRAMES=${FRAMES:-400}
BURN_IN=${BURN_IN:-400}
DTS=${DTS:-"0.02 0.04 0.06 0.1 0.2"}
MAX_STEPS=${MAX_STEPS:-3}
THREADS=${THREADS:-0}
out=${OUT:-docs/figures/boiling}
mkdir -p "$out"

scripts/setup.sh python3-matplotlib
PYTHON=$(scripts/python.sh)

record() {  # record STUDY VALUE BOILING SUBCOMMAND ARGS... -> one JSON line, tagged
  local study=$1 value=$2 boiling=$3 sub=$4
  shift 4
  echo "boiling_study: $sub $*, boiling $boiling" >&2
  "$TOMO" "$sub" --json --threads "$THREADS" --boiling "$boiling" "$@" |
    "$PYTHON" scripts/plot.py json-record --set study="$study" --set value="$value" \
      --set atmosphere="$boiling" --drop directions --drop resolved_config
}

if [ "${PLOT_ONLY:-0}" != 1 ]; then
  TOMO=$(scripts/tomo_program.sh)
  tmp=$(mktemp)
  trap 'rm -f "$tmp"' EXIT
  for c in $CASES; do
    for b in frozen $BOILING; do
      record wind 0 "$b" wind "$c"
      for dt in $DTS; do
        record dt "$dt" "$b" moao "$c" --frames "$FRAMES" --burn-in "$BURN_IN" \
          --set "time_offsets={dt_s: [$dt]}"
      done
      record auto 0 "$b" moao "$c" --frames "$FRAMES" --burn-in "$BURN_IN" --dt-from-estimate
      record steps "$MAX_STEPS" "$b" moao "$c" --frames "$FRAMES" --burn-in "$BURN_IN" \
        --dt-from-estimate --dt-max-steps "$MAX_STEPS"
    done
  done >"$tmp"
  "$PYTHON" scripts/plot.py json-collect "$tmp" >"$out/boiling_study.json"
fi

j="$out/boiling_study.json"
"$PYTHON" scripts/plot.py boiling-tables "$j" >"$out/boiling_tables.md"
"$PYTHON" scripts/plot.py boiling-study "$j" --out "$out/boiling_study.png"
echo "boiling_study: wrote $j, $out/boiling_tables.md, $out/boiling_study.png" >&2
