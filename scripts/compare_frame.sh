#!/usr/bin/env bash
# The frame of the real-time reconstructor against another commit's, in one run, on this
# machine: builds `tomo` at REV (default: the last commit, HEAD) in a temporary worktree beside
# the current tree's, and the reference FFT workload of ../shared/bench/refbench.cpp when it is
# there, then runs ROUNDS (default 3) interleaved rounds of
#   tomo run CASE --frames FRAMES --burn-in 0 --threads THREADS --json [extra arguments]
# for each, and prints per round the median frame of each, their ratio, and refbench's
# fft_double_ms. The shared machines drift 2-7x between hours: only ratios within one run
# compare. CASE (default elt_8lgs_wide), FRAMES (default 2000), THREADS (default 2).
#   scripts/compare_frame.sh 17aad00 --iterations 1 --set time_offsets.dt_s=[0.05]
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
rev=${1:-HEAD}
shift || true
scripts/setup.sh jq
cmake --preset release >/dev/null
cmake --build --preset release -j2 --target tomo >/dev/null
work=$(mktemp -d)
trap 'git -C "$root" worktree remove --force "$work/ref" >/dev/null 2>&1 || true; rm -rf "$work"' EXIT
git worktree add --detach "$work/ref" "$rev" >/dev/null 2>&1
(cd "$work/ref" && cmake --preset release >/dev/null && cmake --build --preset release -j2 --target tomo >/dev/null)
refbench=""
if [ -f ../shared/bench/refbench.cpp ]; then
  g++ -O3 -march=native -fopenmp ../shared/bench/refbench.cpp -lfftw3 -lfftw3f -lfftw3_omp \
    -lfftw3f_omp -o "$work/refbench"
  refbench="$work/refbench"
fi
run() {
  local tomo=$1
  shift
  "$tomo" run "${CASE:-elt_8lgs_wide}" --frames "${FRAMES:-2000}" --burn-in 0 \
    --threads "${THREADS:-2}" --json "$@" | jq -r '.latency_ms.median'
}
echo "| round | $rev median ms | current median ms | current / $rev | fft_double_ms |"
echo "| --- | --- | --- | --- | --- |"
for r in $(seq 1 "${ROUNDS:-3}"); do
  a=$(run "$work/ref/build/release/bin/tomo" "$@")
  b=$(run "$root/build/release/bin/tomo" "$@")
  f="-"
  [ -n "$refbench" ] && f=$("$refbench" | sed -n 's/^REFBENCH fft_double_ms=\([0-9.]*\).*/\1/p')
  echo "| $r | $a | $b | $(awk -v a="$a" -v b="$b" 'BEGIN { printf "%.3f", b / a }') | $f |"
done
