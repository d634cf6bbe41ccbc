#!/usr/bin/env bash
# The paper's two analytic studies (Ono et al., Section 2.C) on the analytic_3ngs preset, with
# `tomo analytic` (dense Eq. 2C-1, docs/analytic.md):
#   (a) sigma_tomo, sigma_geo, sigma_noise on axis against the NGS ring radius, single versus
#       multi time-step (one previous step, dt = 50 ms);
#   (b) at 200 arcsec, sigma_tomo against the number N of previous steps at dt_max j / N,
#       j = 1..N, for several dt_max.
# Each at several slope-noise levels (the paper does not give its own).
#
# Writes docs/figures/analytic_radius.{json,csv,png}, analytic_steps.{json,csv,png} and
# analytic_tables.md. Environment (defaults in brackets):
#   TOMO    the tomo program [build/release/bin/tomo, built if missing]
#   RADII   ring radii, arcsec ["20 50 80 110 140 170 200"]
#   NOISES  slope noise, rad rms per axis ["1e-9 5e-9 2e-8"]
#   STEPS   numbers of previous steps ["1 2 3 4"];  DT_MAX  dt_max, s ["0.025 0.05 0.1"]
#   DT      the previous step of study (a), s [0.05];  THREADS  dense-algebra threads [0: all]
#   PLOT_ONLY=1  skip the computations: tables and plots from the JSON already written
# About 15-25 s per configuration on 2 cores; the defaults run 57 configurations.
set -euo pipefail
cd "$(dirname "$0")/.."

RADII=${RADII:-"20 50 80 110 140 170 200"}
NOISES=${NOISES:-"1e-9 5e-9 2e-8"}
STEPS=${STEPS:-"1 2 3 4"}
DT_MAX=${DT_MAX:-"0.025 0.05 0.1"}
DT=${DT:-0.05}
THREADS=${THREADS:-0}
out=docs/figures
mkdir -p "$out"

# Tools: gnuplot (plots) and jq (JSON to CSV).
scripts/setup.sh gnuplot-nox jq

TOMO=$(scripts/tomo_program.sh)

analytic() {  # analytic KEY=VALUE... -> one JSON line
  local args=()
  for s in "$@"; do args+=(--set "$s"); done
  "$TOMO" analytic analytic_3ngs --json --threads "$THREADS" "${args[@]}" | jq -c .
}

tmp=$(mktemp)
trap 'rm -f "$tmp"' EXIT
if [ "${PLOT_ONLY:-0}" != 1 ]; then
# --- (a) against the ring radius --------------------------------------------------------------
for noise in $NOISES; do
  for r in $RADII; do
    echo "analytic_study: (a) noise $noise rad, radius $r arcsec" >&2
    analytic "wfs.0.ring.radius_arcsec=$r" "wfs_defaults.noise.sigma_rad=$noise" \
        "time_offsets={dt_s: [$DT]}" |
      jq -c --arg noise "$noise" --argjson r "$r" '{noise_rad: $noise, radius_arcsec: $r} + .'
  done
done >"$tmp"
jq -s . "$tmp" >"$out/analytic_radius.json"
{
  echo "noise_rad,radius_arcsec,n_unknowns,uncorrected_nm,single_tomo_nm,single_geo_nm,single_noise_nm,multi_tomo_nm,multi_geo_nm,multi_noise_nm,exact_single_tomo_nm,exact_single_geo_nm,exact_single_noise_nm,exact_multi_tomo_nm,exact_multi_geo_nm,exact_multi_noise_nm,seconds"
  jq -r '.[] | [.noise_rad, .radius_arcsec, .n_unknowns, .sigma_uncorrected_nm[0],
      .single.sigma_tomo_nm[0], .single.sigma_geo_nm[0], .single.sigma_noise_nm[0],
      .multi.sigma_tomo_nm[0], .multi.sigma_geo_nm[0], .multi.sigma_noise_nm[0],
      .exact_prior.single.sigma_tomo_nm[0], .exact_prior.single.sigma_geo_nm[0],
      .exact_prior.single.sigma_noise_nm[0], .exact_prior.multi.sigma_tomo_nm[0],
      .exact_prior.multi.sigma_geo_nm[0], .exact_prior.multi.sigma_noise_nm[0], .seconds]
      | map(if type == "number" then (. * 1000 | round / 1000) else . end) | @csv' \
    "$out/analytic_radius.json" | tr -d '"'
} >"$out/analytic_radius.csv"

# --- (b) against the number of previous steps, at 200 arcsec ----------------------------------
for noise in $NOISES; do
  for dtm in $DT_MAX; do
    for n in $STEPS; do
      echo "analytic_study: (b) noise $noise rad, dt_max $dtm s, $n steps" >&2
      analytic "wfs.0.ring.radius_arcsec=200" "wfs_defaults.noise.sigma_rad=$noise" \
          "time_offsets={count: $n, dt_max_s: $dtm}" |
        jq -c --arg noise "$noise" --argjson dtm "$dtm" --argjson n "$n" \
          '{noise_rad: $noise, dt_max_s: $dtm, n_steps: $n} + .'
    done
  done
done >"$tmp"
jq -s . "$tmp" >"$out/analytic_steps.json"
{
  echo "noise_rad,dt_max_s,n_steps,offsets_frames,single_tomo_nm,multi_tomo_nm,multi_geo_nm,multi_noise_nm,exact_single_tomo_nm,exact_multi_tomo_nm,exact_multi_geo_nm,exact_multi_noise_nm,seconds"
  jq -r '.[] | [.noise_rad, .dt_max_s, .n_steps, (.time_offsets_frames | map(tostring) | join(" ")),
      .single.sigma_tomo_nm[0], .multi.sigma_tomo_nm[0], .multi.sigma_geo_nm[0],
      .multi.sigma_noise_nm[0], .exact_prior.single.sigma_tomo_nm[0],
      .exact_prior.multi.sigma_tomo_nm[0], .exact_prior.multi.sigma_geo_nm[0],
      .exact_prior.multi.sigma_noise_nm[0], .seconds]
      | map(if type == "number" then (. * 1000 | round / 1000) else . end) | @csv' \
    "$out/analytic_steps.json" | tr -d '"'
} >"$out/analytic_steps.csv"
fi  # PLOT_ONLY

# --- Markdown tables ----------------------------------------------------------------------------
{
  echo "<!-- written by scripts/analytic_study.sh; L^T L regulariser unless marked exact -->"
  for noise in $NOISES; do
    echo
    echo "**(a) sigma_noise = $noise rad, dt = $DT s** (nm; single / multi time-step)"
    echo
    echo "| radius [arcsec] | tomo single | geo single | noise single | tomo multi | geo multi | noise multi | tomo single, exact | tomo multi, exact |"
    echo "|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    jq -r --arg noise "$noise" '.[] | select(.noise_rad == $noise) |
        "| \(.radius_arcsec) | \(.single.sigma_tomo_nm[0]*10|round/10) | \(.single.sigma_geo_nm[0]*10|round/10) | \(.single.sigma_noise_nm[0]*10|round/10) | \(.multi.sigma_tomo_nm[0]*10|round/10) | \(.multi.sigma_geo_nm[0]*10|round/10) | \(.multi.sigma_noise_nm[0]*10|round/10) | \(.exact_prior.single.sigma_tomo_nm[0]*10|round/10) | \(.exact_prior.multi.sigma_tomo_nm[0]*10|round/10) |"' \
      "$out/analytic_radius.json"
  done
  for noise in $NOISES; do
    echo
    echo "**(b) sigma_noise = $noise rad, 200 arcsec** (sigma_tomo, nm, multi time-step; exact prior in brackets)"
    echo
    printf "| dt_max [s] | single |"
    for n in $STEPS; do printf " N = %s |" "$n"; done
    echo
    printf "|---:|---:|"
    for n in $STEPS; do printf -- "---:|"; done
    echo
    for dtm in $DT_MAX; do
      jq -r --arg noise "$noise" --argjson dtm "$dtm" '[.[] | select(.noise_rad == $noise and .dt_max_s == $dtm)] |
          "| \($dtm) | \(.[0].single.sigma_tomo_nm[0]*10|round/10) |" +
          (map(" \(.multi.sigma_tomo_nm[0]*10|round/10) (\(.exact_prior.multi.sigma_tomo_nm[0]*10|round/10)) |") | join(""))' \
        "$out/analytic_steps.json"
    done
  done
} >"$out/analytic_tables.md"

# --- Plots ------------------------------------------------------------------------------------
term="png size 1500,480"
gnuplot -e "set terminal pngcairo" >/dev/null 2>&1 && term="pngcairo size 1500,480 font ',10'"
set -- $NOISES
n_noise=$#
{
  echo "set terminal $term"
  echo "set output '$out/analytic_radius.png'"
  echo "set datafile separator ','"
  echo "set multiplot layout 1,$n_noise title 'analytic\\_3ngs: on-axis tomographic error (Eq. 2C-1, PTT removed), L^TL regulariser; single (red, solid) vs multi time-step dt = $DT s (blue, dashed)'"
  echo "set xlabel 'NGS ring radius [arcsec]'; set ylabel 'error [nm]'; set grid; set key top left"
  echo "set xrange [0:*]; set yrange [0:*]"
  for noise in $NOISES; do
    f="strcol(1) eq '$noise'"
    echo "set title 'slope noise $noise rad'"
    echo "plot '$out/analytic_radius.csv' using 2:($f ? \$5 : NaN) w lp lc rgb 'red' lw 2 pt 9 t 'tomo, single', \
      '' using 2:($f ? \$6 : NaN) w lp lc rgb 'red' lw 1 pt 5 t 'geo, single', \
      '' using 2:($f ? \$7 : NaN) w lp lc rgb 'red' lw 1 pt 7 t 'noise, single', \
      '' using 2:($f ? \$8 : NaN) w lp lc rgb 'blue' dt 2 lw 2 pt 8 t 'tomo, multi', \
      '' using 2:($f ? \$9 : NaN) w lp lc rgb 'blue' dt 2 lw 1 pt 4 t 'geo, multi', \
      '' using 2:($f ? \$10 : NaN) w lp lc rgb 'blue' dt 2 lw 1 pt 6 t 'noise, multi'"
  done
  echo "unset multiplot"
} | gnuplot
{
  echo "set terminal $term"
  echo "set output '$out/analytic_steps.png'"
  echo "set datafile separator ','"
  echo "set multiplot layout 1,$n_noise title 'analytic\\_3ngs at 200 arcsec: sigma\\_tomo against the number of previous steps (at dt\\_max j/N), L^TL regulariser'"
  echo "set xlabel 'number of previous steps N'; set ylabel 'sigma\\_tomo [nm]'; set grid; set key bottom left box opaque"
  echo "set xrange [0.5:*]; set yrange [0:*]; set xtics 1"
  colours=(red dark-green blue magenta orange)
  for noise in $NOISES; do
    single=$(jq -r --arg noise "$noise" '[.[] | select(.noise_rad == $noise)][0].single.sigma_tomo_nm[0] * 10 | round / 10' \
      "$out/analytic_steps.json")
    echo "set title 'slope noise $noise rad (single time-step: $single nm)'"
    line="plot "
    k=0
    for dtm in $DT_MAX; do
      f="strcol(1) eq '$noise' && abs(\$2 - $dtm) < 1e-9"
      line+="'$out/analytic_steps.csv' using 3:($f ? \$6 : NaN) w lp lw 2 pt 7 lc rgb '${colours[$k]}' t 'dt\\_max = $dtm s', "
      k=$((k + 1))
    done
    echo "${line%, }"
  done
  echo "unset multiplot"
} | gnuplot
echo "analytic_study: wrote $out/analytic_radius.{json,csv,png}, $out/analytic_steps.{json,csv,png}, $out/analytic_tables.md" >&2
