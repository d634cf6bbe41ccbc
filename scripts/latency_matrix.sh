#!/usr/bin/env bash
# Latency of the real-time reconstructor (tomo run) over the matrix of cases: elt_8lgs_narrow
# and elt_8lgs_wide; single step, one previous step (50 ms) and 4 previous steps (up to
# 50 ms); float and double; 1 and 2 threads. Prints a markdown table (milliseconds) on
# standard output. FRAMES (default 10000) frames per run; CASES, STEPS, PRECISIONS, THREADS
# restrict the matrix, e.g. PRECISIONS=double THREADS=2. WISDOM_DIR: plan the FFTs from the
# FFTW wisdom files WISDOM_DIR/fftw_wisdom_<precision> (made on first use; measured plans,
# reproducible; docs/solver.md). Extra arguments go to tomo run.
# The accuracy columns of tomo run are not shown: they need a burn-in (docs/solver.md) and
# come from scripts/convergence_study.sh; the runs here use --burn-in 0.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh jq
cmake --preset release >/dev/null
cmake --build --preset release -j2 --target tomo >/dev/null
frames=${FRAMES:-10000}
echo "| case | precision | threads | median | p99 | p99.9 | max | one iteration | allocations per frame |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"
for c in ${CASES:-narrow wide}; do
  for steps in ${STEPS:-single multi1 multi4}; do
    case $steps in
      single) set_offsets='time_offsets.dt_s=[]' ;;
      multi1) set_offsets='time_offsets.dt_s=[0.05]' ;;
      multi4) set_offsets='time_offsets={count: 4, dt_max_s: 0.05}' ;;
    esac
    for p in ${PRECISIONS:-float double}; do
      wisdom=()
      if [ -n "${WISDOM_DIR:-}" ]; then
        mkdir -p "$WISDOM_DIR"
        wisdom=(--fft-wisdom "$WISDOM_DIR/fftw_wisdom_$p")
      fi
      for t in ${THREADS:-1 2}; do
        build/release/bin/tomo run "elt_8lgs_$c" --set "$set_offsets" --frames "$frames" \
          --threads "$t" --precision "$p" --burn-in 0 --json "${wisdom[@]}" "$@" |
          jq -r --arg name "${c}_$steps" '"| \($name) (\(.n_unknowns)) | \(.precision) | \(.threads) | \(.latency_ms.median*100|round/100) | \(.latency_ms.p99*100|round/100) | \(.latency_ms.p999*100|round/100) | \(.latency_ms.max*10|round/10) | \(.iteration_ms*100|round/100) | \(.allocations_per_frame) |"'
      done
    done
  done
done
