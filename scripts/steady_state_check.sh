#!/usr/bin/env bash
# Is the MOAO study (scripts/moao_study.sh) in its steady state? For each case, two paired
# `tomo moao` runs (dt = 50 ms, one previous step), each with a check pair of reconstructors on
# the same slopes and the same evaluated frames (docs/moao.md, "Steady state"):
#   burn_in:    the main pair after 4 x the study's burn-in, the check pair after the study's;
#   iterations: the main pair at the study's iterations per frame, the check pair at twice them.
# The pairs see the same turbulence and noise, so `check.k_sr_over_radii_change` is what the
# burn-in or the iterations alone do to k_SR (the study asks for less than 1%).
# Writes $OUT/steady_state_${CASE}_${CHECK}_it${N}.json per case and check, N its
# iterations per frame (the run's record, with its command).
# Environment (defaults in brackets):
#   TOMO     the tomo program [build/release/bin/tomo, built if missing]
#   CASES    presets ["elt_8lgs_narrow elt_8lgs_wide"]
#   FRAMES   [400];  BURN_IN  the study's [1600];  ITERATIONS  the study's (scripts/study_iterations.sh);  THREADS [2]
#   CHECKS   which ["burn_in iterations"]
#   OUT      the folder written [docs/figures/moao_elongated]
set -euo pipefail
cd "$(dirname "$0")/.."
CASES=${CASES:-"elt_8lgs_narrow elt_8lgs_wide"}
FRAMES=${FRAMES:-400}
BURN_IN=${BURN_IN:-1600}
THREADS=${THREADS:-2}
out=${OUT:-docs/figures/moao_elongated}
mkdir -p "$out"
scripts/setup.sh python3-matplotlib
PYTHON=$(scripts/python.sh)
TOMO=$(scripts/tomo_program.sh)
for c in $CASES; do
  n=$(scripts/study_iterations.sh "$c")
  for check in ${CHECKS:-burn_in iterations}; do
    tmp=$(mktemp)
    args=(--set 'time_offsets={dt_s: [0.05]}' --frames "$FRAMES" --iterations "$n"
      --threads "$THREADS" --json)
    if [ "$check" = burn_in ]; then
      args+=(--burn-in $((4 * BURN_IN)) --check-burn-in "$BURN_IN")
    else
      args+=(--burn-in "$BURN_IN" --check-iterations $((2 * n)))
    fi
    echo "steady_state_check: $c, $check" >&2
    "$TOMO" moao "$c" "${args[@]}" |
      "$PYTHON" scripts/plot.py json-record --set case="$c" --set steady_state_check="$check" \
        --set command="tomo moao $c --set 'time_offsets={dt_s: [0.05]}' ${args[*]:2}" \
        --drop directions --drop resolved_config >>"$tmp"
    f="$out/steady_state_${c}_${check}_it$n.json"
    "$PYTHON" scripts/plot.py json-collect "$tmp" >"$f"
    rm -f "$tmp"
    echo "steady_state_check: wrote $f" >&2
  done
done
