#!/usr/bin/env bash
# Sets up, builds (Release) and runs the main job on the embedded default case.
# Extra arguments go to `tomo`, e.g. scripts/main.sh --json.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cmake --preset release >/dev/null
cmake --build --preset release -j2 --target tomo >/dev/null
exec build/release/bin/tomo info --time "$@"
