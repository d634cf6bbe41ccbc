#!/usr/bin/env bash
# Sets up, builds and runs the whole test suite. TOMO_WERROR=ON (as CI sets it) makes every
# compiler warning an error.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cmake --preset release ${TOMO_WERROR:+-DTOMO_WERROR=$TOMO_WERROR}
cmake --build --preset release -j2
ctest --preset release
