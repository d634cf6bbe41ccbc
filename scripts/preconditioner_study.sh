#!/usr/bin/env bash
# FD against the two-level preconditioner fd-coarse (docs/solver.md, "A preconditioner that
# knows the footprints"): for elt_8lgs_narrow and elt_8lgs_wide, single and multi time-step,
# and elt_8lgs_ring300 (single step, coarse spacing 8), the error against iterations from a
# cold start (two frames, double), and the transient of the real-time reconstructor (float,
# previous-solution start, the steady-state iteration count of the convergence study) from a
# cold start and after a wind update of 5 m/s on every layer, each against the converged
# solution of its frames and against a run left uninterrupted since twice FRAMES frames earlier
# (--transient-lead). Writes docs/figures/precond/<case>.json and the CSV files of tomo
# converge --out, then the plots (scripts/plot.py convergence and transient). About 17
# minutes on 2 cores.
#   FRAMES (default 500): frames of each transient phase.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake --preset release >/dev/null
cmake --build --preset release -j2 --target tomo >/dev/null
scripts/setup.sh python3-matplotlib python3-astropy
PYTHON=$(scripts/python.sh)
out=docs/figures/precond
mkdir -p "$out"
for c in "elt_8lgs_narrow [] 1 4" "elt_8lgs_narrow [0.05] 3 4" "elt_8lgs_wide [] 1 4" \
  "elt_8lgs_wide [0.05] 1 4" "elt_8lgs_ring300 [] 4 8"; do
  read -r name dt iterations spacing <<<"$c"
  label="${name}_$([ "$dt" = "[]" ] && echo single || echo multi)"
  [ "$name" = elt_8lgs_ring300 ] && label=$name
  build/release/bin/tomo converge "$name" --set "time_offsets.dt_s=$dt" --frames 4 --burn-in 1 \
    --cold-frames 2 --cold-iterations 30 --warm-max-fd 1 --preconditioners fd,fd-coarse \
    --coarse-spacing "$spacing" --tolerance 1e-5 --transient-frames "${FRAMES:-500}" \
    --transient-every 10 --transient-iterations "$iterations" --out "$out/$label" --json \
    --quiet >"$out/$label.json"
  "$PYTHON" scripts/plot.py convergence "$out/$label.json" --start cold --title "$label" \
    --out "$out/${label}_cold.png"
  "$PYTHON" scripts/plot.py transient "$out/$label.json" --title "$label" \
    --out "$out/${label}_transient.png"
done
# FD with start frames of 15 fd-coarse iterations (docs/solver.md, "Starting the real-time
# reconstructor"), on the wide cases.
for c in "[] 1 single" "[0.05] 1 multi"; do
  read -r dt iterations kind <<<"$c"
  build/release/bin/tomo converge elt_8lgs_wide --set "time_offsets.dt_s=$dt" --frames 2 \
    --burn-in 1 --cold-frames 1 --cold-iterations 2 --warm-max-fd 1 --preconditioners fd \
    --tolerance 1e-5 --transient-frames "${FRAMES:-500}" --transient-every 10 \
    --transient-iterations "$iterations" --start-iterations 15 --start-preconditioner fd-coarse \
    --json --quiet >"$out/elt_8lgs_wide_${kind}_start_frames.json"
  "$PYTHON" scripts/plot.py transient "$out/elt_8lgs_wide_${kind}_start_frames.json" \
    --title "elt_8lgs_wide_${kind}, FD with fd-coarse start frames" \
    --out "$out/elt_8lgs_wide_${kind}_start_frames.png"
done
