#!/usr/bin/env bash
# The soak of docs/robustness.md: `tomo soak` (the C interface with corrupted input and
# updates from another thread, against a clean run) on 10^6 frames of small and 10^5 of
# elt_8lgs_wide. Builds the release preset first; writes each run's JSON summary into the
# folder given (default: build/soak) and prints the summaries. One thread per reconstructor,
# so that the two reconstructors and the updating thread share 2 cores without oversubscribing
# them. Exit status: non-zero when a run found an allocation on the real-time thread, a
# non-finite output, an unexpected return code, or a final drift beyond 0.25 (docs/robustness.md:
# the drift measures the solver's memory and does not vanish).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-build/soak}
scripts/setup.sh
cmake --preset release >/dev/null
cmake --build --preset release -j2 --target tomo >/dev/null
mkdir -p "$out"
status=0
run() {
  local name=$1
  shift
  echo "soak: $name" >&2
  build/release/bin/tomo soak "$@" --threads 1 --quiet-tail 10000 --max-drift 0.25 --json \
    >"$out/$name.json" || status=1
  "$(scripts/python.sh)" -c "import json,sys; j=json.load(open(sys.argv[1])); \
print({k: j[k] for k in ('config', 'frames', 'seconds', 'allocations_realtime_thread', \
'nonfinite_outputs', 'unexpected_return_codes', 'corrupted_frames', 'updates', \
'frames_held', 'frames_failed', 'drift', 'ok')})" "$out/$name.json"
}
run small small --frames 1000000 --update-every 20000
run elt_8lgs_wide elt_8lgs_wide --frames 100000 --update-every 5000
exit $status
