#!/usr/bin/env bash
# The paper's MOAO studies (Ono et al., Section 3) with `tomo moao` (end-to-end simulation,
# docs/moao.md) on the elt_8lgs_narrow and elt_8lgs_wide presets:
#   (a) the Strehl profile over the field, single against multi time-step (dt = 50 ms);
#   (b) k_SR (multi / single Strehl) against dt, one previous step;
#   (c) k_SR against the number N of previous steps at dt_max j / N, j = 1..N (dt_max 100 ms);
#   (d) k_SR against a wind error of the multi time-step model, along (e_par) and across
#       (e_perp) every layer's wind, dt = 50 ms.
#
# Writes docs/figures/moao_study.json (one record per run), moao_tables.md and moao_study.png.
# Environment (defaults in brackets):
#   TOMO     the tomo program [build/release/bin/tomo, built if missing]
#   CASES    presets ["elt_8lgs_narrow elt_8lgs_wide"]
#   FRAMES   evaluated frames [400];  BURN_IN  frames before them [1600: after 400, k_SR is
#            still 2-3% low on the wide case, docs/moao.md]
#   DTS      study (b), s ["0.02 0.05 0.1 0.2"];  STEPS  study (c) ["1 2 3"]
#   ERRORS   study (d), m/s ["-8 -4 4 8"];  THREADS  [0: all]
#   ITERATIONS  FDPCG iterations per frame, both reconstructors: a number, or CASE=N pairs
#            (scripts/study_iterations.sh: narrow 16, wide 8)
#   OUT      the folder written [docs/figures]
#   PLOT_ONLY=1  tables and plot from the JSON already written
# About 1.5-3.5 min per run on 2 cores; the defaults make 15 runs per case (50-100 min in all).
set -euo pipefail
cd "$(dirname "$0")/.."

CASES=${CASES:-"elt_8lgs_narrow elt_8lgs_wide"}
FRAMES=${FRAMES:-400}
BURN_IN=${BURN_IN:-1600}
DTS=${DTS:-"0.02 0.05 0.1 0.2"}
STEPS=${STEPS:-"1 2 3"}
ERRORS=${ERRORS:-"-8 -4 4 8"}
THREADS=${THREADS:-0}
out=${OUT:-docs/figures}
mkdir -p "$out"

# Tables and plot: scripts/plot.py (matplotlib; astropy for its FITS subcommands).
scripts/setup.sh python3-matplotlib python3-astropy
PYTHON=$(scripts/python.sh)

moao() {  # moao CASE STUDY VALUE ARGS... -> one JSON line, tagged
  local case=$1 study=$2 value=$3
  shift 3
  echo "moao_study: $case, ($study) $value" >&2
  "$TOMO" moao "$case" --json --frames "$FRAMES" --burn-in "$BURN_IN" --threads "$THREADS" \
    --iterations "$(scripts/study_iterations.sh "$case")" "$@" |
    "$PYTHON" scripts/plot.py json-record --set study="$study" --set value="$value" --drop directions
}

if [ "${PLOT_ONLY:-0}" != 1 ]; then
  TOMO=$(scripts/tomo_program.sh)
  tmp=$(mktemp)
  trap 'rm -f "$tmp"' EXIT
  for c in $CASES; do
    # The dt = 50 ms run is also the dt = 50 ms and the no-error points of (b) and (d).
    base=$(moao "$c" a 0.05 --set "time_offsets={dt_s: [0.05]}")
    for tag in "a 0.05" "b 0.05" "d_par 0" "d_perp 0"; do
      set -- $tag
      "$PYTHON" scripts/plot.py json-record --set study="$1" --set value="$2" <<<"$base"
    done
    for dt in $DTS; do
      [ "$dt" = 0.05 ] || moao "$c" b "$dt" --set "time_offsets={dt_s: [$dt]}"
    done
    for n in $STEPS; do
      moao "$c" c "$n" --set "time_offsets={count: $n, dt_max_s: 0.1}"
    done
    for e in $ERRORS; do
      moao "$c" d_par "$e" --set "time_offsets={dt_s: [0.05]}" --wind-error-parallel "$e"
      moao "$c" d_perp "$e" --set "time_offsets={dt_s: [0.05]}" --wind-error-perpendicular "$e"
    done
  done >"$tmp"
  "$PYTHON" scripts/plot.py json-collect "$tmp" >"$out/moao_study.json"
fi

# --- Markdown tables and the plot of the Strehl profiles of (a) (scripts/plot.py) ------------
j="$out/moao_study.json"
"$PYTHON" scripts/plot.py moao-tables "$j" --cases "$CASES" >"$out/moao_tables.md"
"$PYTHON" scripts/plot.py moao-profiles "$j" --cases "$CASES" --out "$out/moao_study.png"
echo "moao_study: wrote $j, $out/moao_tables.md, $out/moao_study.png" >&2
