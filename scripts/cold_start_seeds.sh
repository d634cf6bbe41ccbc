#!/usr/bin/env bash
# The cold start of FD and fd-coarse on independent atmospheres (docs/solver.md, "The cold
# start on independent atmospheres"): tomo converge on two cold frames of each of SEEDS
# seeds (default 8) for elt_8lgs_narrow and elt_8lgs_wide, single and multi time-step, and
# elt_8lgs_ring300 (single step, coarse spacing 8). Writes docs/figures/precond/seeds/
# <case>_seed<S>.json and summary.md: per case and preconditioner, the iterations to 1% of
# each seed's cold frames, and those of all the frames together (errors in quadrature). About
# 7 minutes on 2 cores.
#   SEEDS (default 8); CASES (default all five: elt_8lgs_narrow_single elt_8lgs_narrow_multi
#   elt_8lgs_wide_single elt_8lgs_wide_multi elt_8lgs_ring300); OUT (default
#   docs/figures/precond/seeds); extra arguments go to tomo converge (after the coarse
#   spacing, so --coarse-layer-spacings replaces it); SUMMARY_ONLY=1 writes summary.md from
#   the JSON files there without running anything.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${SUMMARY_ONLY:-}" ]; then
  cmake --preset release >/dev/null
  cmake --build --preset release -j2 --target tomo >/dev/null
fi
PYTHON=$(scripts/python.sh)
out=${OUT:-docs/figures/precond/seeds}
mkdir -p "$out"
for c in "elt_8lgs_narrow [] 4" "elt_8lgs_narrow [0.05] 4" "elt_8lgs_wide [] 4" \
  "elt_8lgs_wide [0.05] 4" "elt_8lgs_ring300 [] 8"; do
  read -r name dt spacing <<<"$c"
  label="${name}_$([ "$dt" = "[]" ] && echo single || echo multi)"
  [ "$name" = elt_8lgs_ring300 ] && label=$name
  [[ -z "${SUMMARY_ONLY:-}" && " ${CASES:-$label} " == *" $label "* ]] || continue
  for seed in $(seq 1 "${SEEDS:-8}"); do
    build/release/bin/tomo converge "$name" --set "time_offsets.dt_s=$dt" --seed "$seed" \
      --frames 2 --burn-in 1 --cold-frames 2 --cold-iterations 30 --warm-max-fd 1 \
      --preconditioners fd,fd-coarse --coarse-spacing "$spacing" --tolerance 1e-5 --json \
      --quiet "$@" >"$out/${label}_seed$seed.json"
  done
done
"$PYTHON" - "$out" >"$out/summary.md" <<'PY'
import glob, json, math, os, re, statistics, sys
folder = sys.argv[1]
order = ["elt_8lgs_narrow_single", "elt_8lgs_narrow_multi", "elt_8lgs_wide_single",
         "elt_8lgs_wide_multi", "elt_8lgs_ring300"]
runs = {}
for path in sorted(glob.glob(os.path.join(folder, "*_seed*.json"))):
    label, seed = re.fullmatch(r"(.*)_seed(\d+)\.json", os.path.basename(path)).groups()
    runs.setdefault(label, []).append((int(seed), json.load(open(path))))
print("| case | seeds | the cold frames' converged error, per seed [nm] | preconditioner "
      "(coarse spacings) | iterations to 1%, per seed | median | all frames: error over "
      "converged after 5 / 10 / 15 / 30 | all frames: to 1% |")
print("| --- | --- | --- | --- | --- | --- | --- | --- |")
for label in sorted(runs, key=lambda l: order.index(l) if l in order else len(order)):
    rs = runs[label]
    rs.sort()
    conv = [j["cold_converged_error_nm"] for _, j in rs]
    c2 = statistics.fmean(c * c for c in conv)
    for p in ("fd", "fd-coarse"):
        counts = [j[p]["cold"]["iterations_to_1pct"] for _, j in rs]
        n_it = len(rs[0][1][p]["cold"]["error_nm"])
        pooled = [math.sqrt(statistics.fmean(j[p]["cold"]["error_nm"][i] ** 2 for _, j in rs)
                            / c2) for i in range(n_it)]
        to1 = next((i for i, r in enumerate(pooled) if r <= 1.01), None)
        reached = sorted(c if c is not None else math.inf for c in counts)
        med = statistics.median(reached)
        fmt = lambda c: "-" if c is None else str(c)
        sp = ",".join(str(v) for v in rs[0][1]["coarse_layer_spacings"])
        print(f"| `{label}` | {len(rs)} | {', '.join(f'{c:.0f}' for c in conv)} | "
              f"{p + f' ({sp})' if p == 'fd-coarse' else p} | "
              f"{', '.join(fmt(c) for c in counts)} | "
              f"{'over 30' if math.isinf(med) else f'{med:g}'} | "
              f"{' / '.join(f'{pooled[i]:.3f}' for i in (5, 10, 15, 30) if i < n_it)} | "
              f"{fmt(to1)} |")
PY
cat "$out/summary.md"
