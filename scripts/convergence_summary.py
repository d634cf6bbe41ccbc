#!/usr/bin/env python3
"""Markdown summary of the tomo converge JSON files in docs/figures (used by docs/solver.md)."""
import glob
import json
import os
import sys

folder = sys.argv[1] if len(sys.argv) > 1 else "docs/figures"
rows = []
for path in sorted(glob.glob(os.path.join(folder, "converge_*.json"))):
    j = json.load(open(path))
    name = os.path.basename(path)[len("converge_"):-len(".json")]
    conv = j["converged_error_nm"]
    rows.append(f"\n### {name}\n")
    rows.append(f"{j['n_unknowns']} unknowns, offsets {j['time_offsets_frames']} frames; "
                f"uncorrected {j['uncorrected_nm']:.0f} nm, converged {conv:.0f} nm "
                f"(FDPCG to a relative residual of {j['converged']['rel_tolerance']:g}, "
                f"{j['converged']['mean_iterations_warm']:.0f} warm-started iterations per frame); "
                f"1% target {1.01 * conv:.0f} nm.\n")
    rows.append("| preconditioner | start | iterations to 1% | error after 1, 2, 5 (warm: per frame) / 10, 20, 30 (cold) iterations [nm] | vs converged [nm] |")
    rows.append("| --- | --- | --- | --- | --- |")
    for p in ("fd", "jacobi", "none"):
        if p not in j:
            continue
        for mode in ("cold", "previous", "advected"):
            m = j[p][mode]
            e, c = m["error_nm"], m["error_vs_converged_nm"]
            if mode == "cold":
                idx = [i for i in (10, 20, 30) if i < len(e)]
            else:
                idx = [i - 1 for i in (1, 2, 5) if i - 1 < len(e)]
            it = m["iterations_to_1pct"]
            rows.append(f"| {p} | {mode} | {it if it is not None else 'not reached'} | "
                        + ", ".join(f"{e[i]:.0f}" for i in idx) + " | "
                        + ", ".join(f"{c[i]:.0f}" for i in idx) + " |")
print("\n".join(rows))
