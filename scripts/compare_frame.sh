#!/usr/bin/env bash
# The frame of the real-time reconstructor against another commit's, in one run, on this
# machine: builds `tomo` at REV (default: the last commit, HEAD) in build/ref/REV (a worktree,
# kept and reused by later runs) beside the current tree's, and the reference FFT workload of
# ../shared/bench/refbench.cpp when it is there, then runs ROUNDS (default 3) interleaved
# rounds of
#   tomo run CASE --frames FRAMES --burn-in BURN_IN --threads THREADS --json [extra arguments]
# for each, and prints per round the median frame of each, their ratio, refbench's
# fft_double_ms and the current frame over it; then the medians of the ratios over the rounds.
# The shared machines drift 2-7x between hours: only ratios within one run compare.
# CASE (default elt_8lgs_wide), FRAMES (default 2000), BURN_IN (default 0), THREADS (default 2);
# REF_ARGS, when set, replaces the extra arguments for REV (an option it does not have);
# KEY (default latency_ms.median) the figure of the JSON compared, e.g. KEY=iteration_ms.
#   scripts/compare_frame.sh 17aad00 --iterations 1 --set time_offsets.dt_s=[0.05]
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
rev=${1:-HEAD}
shift || true
scripts/setup.sh jq
cmake --preset release >/dev/null
cmake --build --preset release -j2 --target tomo >/dev/null
sha=$(git rev-parse --short "$rev")
ref="$root/build/ref/$sha"
if [ ! -x "$ref/build/release/bin/tomo" ]; then
  rm -rf "$ref"
  git worktree prune
  git worktree add --detach "$ref" "$sha" >/dev/null 2>&1
  (cd "$ref" && cmake --preset release >/dev/null && cmake --build --preset release -j2 --target tomo >/dev/null)
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
refbench=""
if [ -f ../shared/bench/refbench.cpp ]; then
  g++ -O3 -march=native -fopenmp ../shared/bench/refbench.cpp -lfftw3 -lfftw3f -lfftw3_omp \
    -lfftw3f_omp -o "$work/refbench"
  refbench="$work/refbench"
fi
run() {
  local tomo=$1
  shift
  "$tomo" run "${CASE:-elt_8lgs_wide}" --frames "${FRAMES:-2000}" --burn-in "${BURN_IN:-0}" \
    --threads "${THREADS:-2}" --json "$@" | jq -r ".${KEY:-latency_ms.median}"
}
ref_args=("$@")
[ -n "${REF_ARGS+x}" ] && read -r -a ref_args <<<"$REF_ARGS"
echo "| round | $sha ${KEY:-median} ms | current ${KEY:-median} ms | current / $sha | fft_double_ms | current / fft_double_ms |"
echo "| --- | --- | --- | --- | --- | --- |"
ratios=() fft_ratios=()
for r in $(seq 1 "${ROUNDS:-3}"); do
  a=$(run "$ref/build/release/bin/tomo" "${ref_args[@]}")
  b=$(run "$root/build/release/bin/tomo" "$@")
  f="-" q="-"
  if [ -n "$refbench" ]; then
    f=$("$refbench" | sed -n 's/^REFBENCH fft_double_ms=\([0-9.]*\).*/\1/p')
    q=$(awk -v b="$b" -v f="$f" 'BEGIN { printf "%.3f", b / f }')
    fft_ratios+=("$q")
  fi
  ratio=$(awk -v a="$a" -v b="$b" 'BEGIN { printf "%.3f", b / a }')
  ratios+=("$ratio")
  echo "| $r | $a | $b | $ratio | $f | $q |"
done
median() { printf '%s\n' "$@" | sort -g | awk '{ v[NR] = $1 } END { print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2 }'; }
echo "median current / $sha: $(median "${ratios[@]}")"
[ ${#fft_ratios[@]} -gt 0 ] && echo "median current / fft_double_ms: $(median "${fft_ratios[@]}")"
exit 0
