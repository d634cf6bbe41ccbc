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
#   FRAMES   evaluated frames [400];  BURN_IN  frames before them [400]
#   DTS      study (b), s ["0.02 0.05 0.1 0.2"];  STEPS  study (c) ["1 2 3"]
#   ERRORS   study (d), m/s ["-8 -4 4 8"];  THREADS  [0: all]
#   PLOT_ONLY=1  tables and plot from the JSON already written
# About 25-50 s per run on 2 cores; the defaults make 15 runs per case (15-25 min in all).
set -euo pipefail
cd "$(dirname "$0")/.."

CASES=${CASES:-"elt_8lgs_narrow elt_8lgs_wide"}
FRAMES=${FRAMES:-400}
BURN_IN=${BURN_IN:-400}
DTS=${DTS:-"0.02 0.05 0.1 0.2"}
STEPS=${STEPS:-"1 2 3"}
ERRORS=${ERRORS:-"-8 -4 4 8"}
THREADS=${THREADS:-0}
out=docs/figures
mkdir -p "$out"

scripts/setup.sh gnuplot-nox jq

TOMO=$(scripts/tomo_program.sh)

moao() {  # moao CASE STUDY VALUE ARGS... -> one JSON line, tagged
  local case=$1 study=$2 value=$3
  shift 3
  echo "moao_study: $case, ($study) $value" >&2
  "$TOMO" moao "$case" --json --frames "$FRAMES" --burn-in "$BURN_IN" --threads "$THREADS" "$@" |
    jq -c --arg study "$study" --arg value "$value" \
      '{study: $study, value: $value} + del(.directions)'
}

if [ "${PLOT_ONLY:-0}" != 1 ]; then
  tmp=$(mktemp)
  trap 'rm -f "$tmp"' EXIT
  for c in $CASES; do
    # The dt = 50 ms run is also the dt = 50 ms and the no-error points of (b) and (d).
    base=$(moao "$c" a 0.05 --set "time_offsets={dt_s: [0.05]}")
    for tag in "a 0.05" "b 0.05" "d_par 0" "d_perp 0"; do
      set -- $tag
      jq -c --arg study "$1" --arg value "$2" '. + {study: $study, value: $value}' <<<"$base"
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
  jq -s . "$tmp" >"$out/moao_study.json"
fi

# --- Markdown tables ----------------------------------------------------------------------------
j="$out/moao_study.json"
r2() { echo "*1000|round/1000"; }
{
  jq -r '.[0] | "<!-- written by scripts/moao_study.sh: tomo moao, \(.frames) frames after \(.burn_in), lag \(.lag_frames) frames, \(.wavelength_m * 1e6) um -->"' "$j"
  echo
  echo "**(a) Strehl over the field, dt = 50 ms** (mean over six azimuths; single / multi, k_SR; the field row: mean over all directions)"
  echo
  echo "| radius [arcsec] | $(for c in $CASES; do printf '%s single | multi | k_SR | ' "$c"; done | sed 's/| $//') |"
  printf '|---:|'; for c in $CASES; do printf -- '---:|---:|---:|'; done; echo
  radii=$(jq -r '[.[] | select(.study == "a")][0].field | map(.radius_arcsec) | join(" ")' "$j")
  for r in $radii field; do
    printf '| %s |' "$r"
    for c in $CASES; do
      jq -r --arg c "$c" --arg r "$r" '.[] | select(.study == "a" and .config == $c) |
          (if $r == "field" then .mean else (.field[] | select(.radius_arcsec == ($r | tonumber))) end) |
          " \(.strehl_single'"$(r2)"') | \(.strehl_multi'"$(r2)"') | \(.k_sr'"$(r2)"') |"' "$j" | tr -d '\n'
    done
    echo
  done
  printf '| k_SR averaged over the radii |'
  for c in $CASES; do
    jq -r --arg c "$c" '.[] | select(.study == "a" and .config == $c) |
        " | | \(.field | map(select(.k_sr != null) | .k_sr) | add / length'"$(r2)"') |"' "$j" | tr -d '\n'
  done
  echo
  for s in "b:dt [s]" "c:previous steps N (dt_max 0.1 s)" "d_par:e_par [m/s]" "d_perp:e_perp [m/s]"; do
    key=${s%%:*} label=${s#*:}
    echo
    echo "**($key) k_SR against $label**: averaged over the radii (the paper's) / of the field's mean Strehls (at 150 and 300 arcsec in brackets)"
    echo
    echo "| $label | $(echo $CASES | sed 's/ / | /g') |"
    printf '|---:|'; for c in $CASES; do printf -- '---:|'; done; echo
    values=$(jq -r --arg k "$key" '[.[] | select(.study == $k) | .value] | unique_by(tonumber) | join(" ")' "$j")
    for v in $values; do
      printf '| %s |' "$v"
      for c in $CASES; do
        jq -r --arg c "$c" --arg k "$key" --arg v "$v" '[.[] | select(.config == $c and .study == $k and .value == $v)][0] |
            if . == null then " |" else
            " \(.field | map(select(.k_sr != null) | .k_sr) | add / length'"$(r2)"') / \(.mean.k_sr'"$(r2)"') (\((.field[] | select(.radius_arcsec == 150)).k_sr'"$(r2)"'), \((.field[] | select(.radius_arcsec == 300)).k_sr'"$(r2)"')) |" end' "$j" | tr -d '\n'
      done
      echo
    done
  done
} >"$out/moao_tables.md"

# --- Plot: the Strehl profiles of (a) ---------------------------------------------------------
term="png size 1200,480"
gnuplot -e "set terminal pngcairo" >/dev/null 2>&1 && term="pngcairo size 1200,480 font ',10'"
set -- $CASES
dat=$(mktemp)
for c in $CASES; do
  jq -r --arg c "$c" '.[] | select(.study == "a" and .config == $c) | .field[] |
      "\(.radius_arcsec) \(.strehl_single) \(.strehl_multi) \(.k_sr)"' "$j"
  printf '\n\n'
done >"$dat"
{
  echo "set terminal $term"
  echo "set output '$out/moao_study.png'"
  echo "set multiplot layout 1,$# title 'tomo moao: H-band Strehl over the field, single (red) vs multi time-step dt = 50 ms (blue); k\\_SR (black, right axis)'"
  echo "set xlabel 'field radius [arcsec]'; set ylabel 'Strehl'; set y2label 'k\\_SR'; set grid"
  echo "set yrange [0:1]; set y2range [0.8:*]; set y2tics; set ytics nomirror; set key top right"
  k=0
  for c in $CASES; do
    echo "set title '${c//_/\\_}'"
    echo "plot '$dat' index $k using 1:2 w lp lc rgb 'red' lw 2 pt 7 t 'single', '' index $k using 1:3 w lp lc rgb 'blue' lw 2 pt 5 t 'multi', '' index $k using 1:4 axes x1y2 w lp lc rgb 'black' dt 2 pt 1 t 'k\\_SR'"
    k=$((k + 1))
  done
  echo "unset multiplot"
} | gnuplot
rm -f "$dat"
echo "moao_study: wrote $j, $out/moao_tables.md, $out/moao_study.png" >&2
