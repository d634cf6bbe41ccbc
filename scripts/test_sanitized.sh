#!/usr/bin/env bash
# Builds everything under AddressSanitizer and UBSan (the `dev` preset: Debug, -fsanitize=
# address,undefined) and runs the whole test suite there. Any sanitizer report fails the test
# that made it. Extra arguments go to ctest (e.g. -LE slow, as CI runs it).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cmake --preset dev ${TOMO_WERROR:+-DTOMO_WERROR=$TOMO_WERROR} >/dev/null
cmake --build --preset dev -j2
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
ctest --preset dev "$@"
