#!/usr/bin/env bash
# Prints the tomo program the study scripts use: $TOMO if set, else build/release/bin/tomo,
# built (Release preset) if it is missing. Run from the repository root.
set -euo pipefail
if [ -n "${TOMO:-}" ]; then
  echo "$TOMO"
  exit 0
fi
if [ ! -x build/release/bin/tomo ]; then
  cmake --preset release >/dev/null
  cmake --build --preset release -j2 --target tomo >/dev/null
fi
echo build/release/bin/tomo
