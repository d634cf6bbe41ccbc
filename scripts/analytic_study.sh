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

# Tools: scripts/plot.py (the records, CSV and tables in Python; plots with matplotlib).
scripts/setup.sh python3-matplotlib python3-astropy
PYTHON=$(scripts/python.sh)
plot() { "$PYTHON" scripts/plot.py "$@"; }

analytic() {  # analytic TAG_ARGS -- KEY=VALUE... -> one JSON line, tagged (plot.py json-record)
  local tags=() args=()
  while [ "$1" != -- ]; do tags+=("$1"); shift; done
  shift
  for s in "$@"; do args+=(--set "$s"); done
  "$TOMO" analytic analytic_3ngs --json --threads "$THREADS" "${args[@]}" |
    plot json-record "${tags[@]}"
}

if [ "${PLOT_ONLY:-0}" != 1 ]; then
TOMO=$(scripts/tomo_program.sh)
tmp=$(mktemp)
trap 'rm -f "$tmp"' EXIT
# --- (a) against the ring radius --------------------------------------------------------------
for noise in $NOISES; do
  for r in $RADII; do
    echo "analytic_study: (a) noise $noise rad, radius $r arcsec" >&2
    analytic --set "noise_rad=$noise" --set-json "radius_arcsec=$r" -- \
      "wfs.0.ring.radius_arcsec=$r" "wfs_defaults.noise.sigma_rad=$noise" \
      "time_offsets={dt_s: [$DT]}"
  done
done >"$tmp"
plot json-collect "$tmp" >"$out/analytic_radius.json"
plot analytic-csv radius "$out/analytic_radius.json" >"$out/analytic_radius.csv"

# --- (b) against the number of previous steps, at 200 arcsec ----------------------------------
for noise in $NOISES; do
  for dtm in $DT_MAX; do
    for n in $STEPS; do
      echo "analytic_study: (b) noise $noise rad, dt_max $dtm s, $n steps" >&2
      analytic --set "noise_rad=$noise" --set-json "dt_max_s=$dtm" --set-json "n_steps=$n" -- \
        "wfs.0.ring.radius_arcsec=200" "wfs_defaults.noise.sigma_rad=$noise" \
        "time_offsets={count: $n, dt_max_s: $dtm}"
    done
  done
done >"$tmp"
plot json-collect "$tmp" >"$out/analytic_steps.json"
plot analytic-csv steps "$out/analytic_steps.json" >"$out/analytic_steps.csv"
fi  # PLOT_ONLY

# --- Markdown tables and plots (scripts/plot.py) ------------------------------------------------
plot analytic-tables "$out/analytic_radius.json" "$out/analytic_steps.json" --noises "$NOISES" \
  --steps "$STEPS" --dt-max "$DT_MAX" --dt "$DT" >"$out/analytic_tables.md"
plot analytic-radius "$out/analytic_radius.json" --noises "$NOISES" --dt "$DT" \
  --out "$out/analytic_radius.png"
plot analytic-steps "$out/analytic_steps.json" --noises "$NOISES" --dt-max "$DT_MAX" \
  --out "$out/analytic_steps.png"
echo "analytic_study: wrote $out/analytic_radius.{json,csv,png}, $out/analytic_steps.{json,csv,png}, $out/analytic_tables.md" >&2
