"""Quickstart: a preset geometry, simulated telemetry through the real-time reconstructor, the
reconstructed science-direction OPD against the true one, and the analytic error."""
import numpy as np

import tomoao

g = tomoao.Geometry("small", ["time_offsets.dt_s=[0.03]"])
print(f"{g.name}: {g.n_unknowns} unknowns, {g.n_slopes} slopes, offsets {g.time_offsets_frames}")

t = tomoao.simulate(g, frames=200, seed=1, truth=True)  # slopes (frames, n_slopes), true OPD
grid = t["science_grid"]  # the nodes of the science OPD (Reconstructor.science_grid too)
x = grid["x0_m"] + grid["dx_m"] * np.arange(grid["nx"])
y = grid["y0_m"] + grid["dx_m"] * np.arange(grid["ny"])
r = np.hypot(*np.meshgrid(x, y)).ravel()  # row-major, x fastest
pupil = (r <= g.telescope["diameter_m"] / 2) & (r >= g.telescope["obstruction_m"] / 2)


def rms_nm(opd):
    """Piston-removed rms over the pupil nodes, nm."""
    return np.std(opd[pupil]) * 1e9


rec = tomoao.Reconstructor(g, iterations=2)
true_rms, residual = [], []
for k, slopes in enumerate(t["slopes"].astype(np.float32)):
    status = rec.reconstruct(slopes)
    assert status["ok"], status
    if k >= 100:  # after the warm-started solver has settled
        truth = t["science_opd"][k, 0]  # metres
        true_rms.append(rms_nm(truth))
        residual.append(rms_nm(rec.science(0) - truth))

print(f"on axis: true OPD {np.mean(true_rms):.0f} nm rms, residual {np.mean(residual):.0f} nm rms")
assert np.mean(residual) < 0.5 * np.mean(true_rms)  # most of the turbulence is reconstructed

a = tomoao.analytic(g)  # what tomo analytic --json prints, arrays as numpy arrays
print(f"analytic error on axis (tip and tilt removed too): {a['single']['sigma_tomo_nm'][0]:.0f} "
      f"nm (single), {a['multi']['sigma_tomo_nm'][0]:.0f} nm (multi time-step)")
