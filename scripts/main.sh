#!/usr/bin/env bash
# Sets up, builds (Release) and runs the main job on the embedded default case: the real-time
# reconstructor on frozen-flow telemetry of elt_8lgs_wide (latency summary and error).
# Extra arguments go to `tomo run`, e.g. scripts/main.sh --json or --frames 10000.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cmake --preset release >/dev/null
cmake --build --preset release -j2 --target tomo >/dev/null
exec build/release/bin/tomo run elt_8lgs_wide "$@"
