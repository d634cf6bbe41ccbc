"""Quickstart: a preset geometry, the real-time reconstructor on a few frames of slopes, and
the reconstructed science-direction OPD."""
import numpy as np

import tomoao

g = tomoao.Geometry("small", ["time_offsets.dt_s=[0.03]"])
print(f"{g.name}: {g.n_unknowns} unknowns, {g.n_slopes} slopes, offsets {g.time_offsets_frames}")

rec = tomoao.Reconstructor(g, iterations=2)
rng = np.random.default_rng(1)
for k in range(10):
    slopes = (1e-6 * rng.standard_normal(g.n_slopes)).astype(np.float32)
    status = rec.reconstruct(slopes)
    assert status["ok"], status

opd = rec.science(0)  # metres, on the pupil nodes of rec.science_grid
grid = rec.science_grid
print(f"science OPD: {grid['nx']} x {grid['ny']} nodes, rms {np.std(opd) * 1e9:.1f} nm")
