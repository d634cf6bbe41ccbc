#!/usr/bin/env bash
# Builds the libFuzzer harnesses (fuzz/: clang, AddressSanitizer and UBSan, in build/fuzz) and
# runs each for SECONDS (default 60) on a copy of its seed corpus fuzz/corpus/NAME, so that a
# run leaves the checked-in corpus as it is; --merge adds the inputs of the run that reach new
# code to it afterwards (libFuzzer -merge=1). Harnesses: config overrides slopes fits (default:
# all, one after the other). Any finding (a crash, a sanitizer report, a broken check, a
# timeout or running out of memory) makes the script exit non-zero once every harness has run;
# the input is kept in build/fuzz/findings/NAME/ and its path printed. docs/fuzzing.md has
# the rest.
#   scripts/fuzz.sh [--merge] [SECONDS] [HARNESS...]
# Environment: FUZZ_TIMEOUT (seconds per input, default 30), FUZZ_RSS_MB (memory limit,
# default 4096), FUZZ_JOBS (build jobs, default 2).
set -euo pipefail
cd "$(dirname "$0")/.."

merge=0
if [ "${1:-}" = "--merge" ]; then
  merge=1
  shift
fi
seconds=60
if [ $# -gt 0 ] && [[ "$1" =~ ^[0-9]+$ ]]; then
  seconds=$1
  shift
fi
all=(config overrides slopes fits)
harnesses=("$@")
[ ${#harnesses[@]} -eq 0 ] && harnesses=("${all[@]}")
for h in "${harnesses[@]}"; do
  if [[ ! " ${all[*]} " =~ " $h " ]]; then
    echo "fuzz: no harness '$h' (there are: ${all[*]})" >&2
    exit 2
  fi
done
timeout_s=${FUZZ_TIMEOUT:-30}
rss_mb=${FUZZ_RSS_MB:-4096}

scripts/setup.sh clang libclang-rt-14-dev libomp-dev
cmake -S fuzz -B build/fuzz -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_C_COMPILER=clang >/dev/null
cmake --build build/fuzz -j"${FUZZ_JOBS:-2}"

root=$PWD
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

dict_of() {
  case "$1" in
    config | overrides) echo "$root/fuzz/config.dict" ;;
    fits) echo "$root/fuzz/fits.dict" ;;
    *) echo "" ;;
  esac
}

# A number from libFuzzer's final statistics (-print_final_stats) in a log.
final_stat() { sed -n "s/^stat::$2: *//p" "$1" | tail -1; }

failed=()
printf '%-10s %8s %12s %8s %8s  %s\n' harness seconds executions new rss_mb result
for h in "${harnesses[@]}"; do
  findings="$root/build/fuzz/findings/$h"
  mkdir -p "$findings" "$work/$h/corpus"
  cp -r "$root/fuzz/corpus/$h/." "$work/$h/corpus/"
  dict=$(dict_of "$h")
  args=(-max_total_time="$seconds" -timeout="$timeout_s" -rss_limit_mb="$rss_mb"
        -print_final_stats=1 -artifact_prefix="$findings/")
  [ -n "$dict" ] && args+=(-dict="$dict")
  start=$(date +%s)
  rc=0
  log="$work/$h/log"
  (cd "$work/$h" && "$root/build/fuzz/bin/${h}_fuzz" "${args[@]}" corpus) >"$log" 2>&1 || rc=$?
  elapsed=$(($(date +%s) - start))
  result=ok
  if [ $rc -ne 0 ]; then
    result="FINDING (exit $rc)"
    failed+=("$h")
  fi
  printf '%-10s %8s %12s %8s %8s  %s\n' "$h" "$elapsed" \
    "$(final_stat "$log" number_of_executed_units)" "$(final_stat "$log" new_units_added)" \
    "$(final_stat "$log" peak_rss_mb)" "$result"
  if [ $rc -ne 0 ]; then
    cp "$log" "$findings/log.txt"
    grep -E "FINDING|ERROR|runtime error|SUMMARY|Test unit written|timeout|out-of-memory" \
      "$log" | head -20 >&2 || true
    echo "fuzz: $h: the input is in $findings/ (log: $findings/log.txt); rerun it with" \
      "build/fuzz/bin/${h}_fuzz FILE" >&2
  fi
  if [ $merge -eq 1 ]; then
    "$root/build/fuzz/bin/${h}_fuzz" -merge=1 -timeout="$timeout_s" -rss_limit_mb="$rss_mb" \
      "$root/fuzz/corpus/$h" "$work/$h/corpus" >"$work/$h/merge.log" 2>&1 ||
      { tail -5 "$work/$h/merge.log" >&2; echo "fuzz: $h: the merge failed" >&2; }
    added=$(grep -o 'MERGE-OUTER: [0-9]* new files' "$work/$h/merge.log" || echo merged)
    echo "fuzz: $h: $added into fuzz/corpus/$h" >&2
  fi
done

if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz: findings in: ${failed[*]}" >&2
  exit 1
fi
