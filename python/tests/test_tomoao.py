"""The Python module against the engine: the C interface bit for bit, SciPy's CG against the
engine's PCG, dot-product tests of the operators, and bad input refused with nothing changed."""
import ctypes
import os

import numpy as np
import pytest
import scipy.sparse.linalg as sla

import c_interface
import tomoao

LIBTOMO_C = os.environ.get("TOMO_LIBTOMO_C")  # the shared C library of the same build


def frame(n, k):
    """A made-up frame of slopes (radians), float32."""
    i = np.arange(n, dtype=np.float64)
    return (1e-6 * np.sin(0.37 * i + 0.9 * k)).astype(np.float32)


def test_geometry_sizes_and_layouts():
    g = tomoao.Geometry("small")
    assert g.n_layers == len(g.layers) and g.n_wfs == len(g.wfs)
    assert g.n_unknowns == sum(l["nx"] * l["ny"] for l in g.layers)
    assert g.n_slopes == sum(2 * len(w["valid_index"]) for w in g.wfs)
    assert g.time_offsets_frames[0] == 0
    w0 = g.wfs[0]
    assert w0["valid"].shape == (w0["n_subapertures"], w0["n_subapertures"])
    assert int(w0["valid"].sum()) == len(w0["valid_index"])
    assert [w["first_slope"] for w in g.wfs] == list(
        np.cumsum([0] + [2 * len(w["valid_index"]) for w in g.wfs[:-1]]))
    # Overrides and YAML text as tomo's --set and files take them.
    assert tomoao.Geometry("small", ["time_offsets.dt_s=[]"]).time_offsets_frames == [0]
    assert "small" in tomoao.presets()


def test_bad_configuration_is_a_config_error_naming_the_key():
    with pytest.raises(tomoao.ConfigError, match=r"telescope\.diamter_m.*unknown key"):
        tomoao.Geometry("small", ["telescope.diamter_m=3"])
    with pytest.raises(ValueError):  # ConfigError is a ValueError
        tomoao.Geometry("not a yaml: [", yaml=True)


@pytest.mark.skipif(LIBTOMO_C is None, reason="TOMO_LIBTOMO_C not set")
def test_reconstructor_equals_the_c_interface_bit_for_bit():
    c = c_interface.load(LIBTOMO_C)
    handle = ctypes.c_void_p()
    # NULL options: the defaults (2 iterations, previous warm start, fd, OpenMP's threads).
    assert c.tomo_rtc_create_from_file(b"small", None, 0, None, ctypes.byref(handle)) == 0
    try:
        g = tomoao.Geometry("small")
        rec = tomoao.Reconstructor(g)
        n = c.tomo_rtc_n_unknowns(handle)
        assert n == g.n_unknowns
        out = np.empty(n, dtype=np.float32)
        for k in range(12):
            s = frame(g.n_slopes, k)
            assert c.tomo_rtc_reconstruct(handle, s.ctypes.data, s.size, None) == 0
            status = rec.reconstruct(s)
            assert status["ok"] and status["frame"] == k
            assert c.tomo_rtc_layers(handle, out.ctypes.data, n) == 0
            assert out.tobytes() == rec.layers.tobytes(), f"frame {k}"
    finally:
        c.tomo_rtc_destroy(handle)


def test_outputs_are_read_only_views_of_the_right_size():
    g = tomoao.Geometry("small")
    rec = tomoao.Reconstructor(g, iterations=3)
    rec.reconstruct(frame(g.n_slopes, 0))
    assert rec.layers.dtype == np.float32 and rec.layers.shape == (g.n_unknowns,)
    assert not rec.layers.flags.writeable
    grid = rec.science_grid
    assert rec.science(0).shape == (grid["nx"] * grid["ny"],)
    with pytest.raises(IndexError):
        rec.science(len(g.science))


def test_bad_input_is_refused_and_changes_nothing():
    g = tomoao.Geometry("small")
    rec = tomoao.Reconstructor(g)
    rec.reconstruct(frame(g.n_slopes, 0))
    before = rec.layers.copy()
    good = frame(g.n_slopes, 1)
    with pytest.raises(TypeError, match="dtype float64, expected float32"):
        rec.reconstruct(good.astype(np.float64))
    with pytest.raises(ValueError, match=rf"slopes: got shape \({g.n_slopes - 1},\)"):
        rec.reconstruct(good[:-1])
    with pytest.raises(ValueError, match="not contiguous"):
        rec.reconstruct(np.repeat(good, 2)[::2])
    with pytest.raises(ValueError, match=r"wind_x_ms\[0\]: got nan"):
        rec.update_wind([float("nan")] + [0.0] * (g.n_layers - 1), [0.0] * g.n_layers)
    with pytest.raises(IndexError):
        rec.flag_subaperture(0, 10**9)
    with pytest.raises(ValueError, match="preconditioner: got 'cg'"):
        tomoao.Reconstructor(g, preconditioner="cg")
    with pytest.raises(ValueError, match="threads: got 1000000, expected 0"):
        tomoao.Reconstructor(g, threads=10**6)  # not a crash in the OpenMP runtime
    with pytest.raises(ValueError, match="outlier_sigma: got -1"):
        tomoao.Reconstructor(g, outlier_sigma=-1)
    with pytest.raises(ValueError, match="max_slope_rad: got nan"):
        tomoao.Reconstructor(g, max_slope_rad=float("nan"))
    with pytest.raises(tomoao.ConfigError, match="threads.*got 1000000"):
        tomoao.NormalOperator(g, threads=10**6)
    assert rec.frames == 1
    assert rec.layers.tobytes() == before.tobytes()
    # A finite outlier is counted and left out; a frame of garbage is held.
    other = tomoao.Reconstructor(g)
    spiked = frame(g.n_slopes, 0)
    spiked[3] = 1.0
    assert other.reconstruct(spiked)["outlier_subapertures"] == 1
    held = other.reconstruct(np.full(g.n_slopes, 0.01, dtype=np.float32))
    assert held["held"] and held["ok"] and held["iterations"] == 0
    # The refused update changed no model: the next frames are those of a reconstructor that
    # never saw the bad calls.
    ref = tomoao.Reconstructor(g)
    ref.reconstruct(frame(g.n_slopes, 0))
    for k in range(1, 4):
        status = rec.reconstruct(frame(g.n_slopes, k))
        assert status["ok"] and not status["model_updated"]
        ref.reconstruct(frame(g.n_slopes, k))
        assert rec.layers.tobytes() == ref.layers.tobytes(), f"frame {k}"


INT_MAX, INT_MIN = 2**31 - 1, -2**31


@pytest.mark.parametrize("name, call", [
    ("Reconstructor iterations", lambda g, v: tomoao.Reconstructor(g, iterations=v)),
    ("Reconstructor threads", lambda g, v: tomoao.Reconstructor(g, threads=v)),
    ("Reconstructor residual_period", lambda g, v: tomoao.Reconstructor(g, residual_period=v)),
    ("Reconstructor coarse_spacing",
     lambda g, v: tomoao.Reconstructor(g, preconditioner="fd-coarse", coarse_spacing=v)),
    ("Reconstructor start_iterations", lambda g, v: tomoao.Reconstructor(g, start_iterations=v)),
    ("science", lambda g, v: tomoao.Reconstructor(g).science(v)),
    ("flag_subaperture wfs", lambda g, v: tomoao.Reconstructor(g).flag_subaperture(v, 0)),
    ("flag_subaperture index", lambda g, v: tomoao.Reconstructor(g).flag_subaperture(0, v)),
    ("flag_wfs", lambda g, v: tomoao.Reconstructor(g).flag_wfs(v)),
    ("NoiseWeight", lambda g, v: tomoao.NoiseWeight(g, v)),
    ("ForwardModel threads", lambda g, v: tomoao.ForwardModel(g, threads=v)),
    ("ray_trace", lambda g, v: tomoao.ForwardModel(g).ray_trace(v)),
    ("gradient", lambda g, v: tomoao.ForwardModel(g).gradient(v)),
    ("NormalOperator threads", lambda g, v: tomoao.NormalOperator(g, threads=v)),
    ("solve max_iterations",
     lambda g, v: tomoao.NormalOperator(g).solve(g, np.ones(g.n_unknowns), max_iterations=v)),
    ("simulate frames", lambda g, v: tomoao.simulate(g, frames=v)),
    ("simulate sim_oversampling", lambda g, v: tomoao.simulate(g, frames=1, sim_oversampling=v)),
    ("analytic threads", lambda g, v: tomoao.analytic(g, threads=v)),
    ("moao frames", lambda g, v: tomoao.moao(g, frames=v)),
    ("moao burn_in", lambda g, v: tomoao.moao(g, frames=2, burn_in=v)),
    ("moao lag_frames", lambda g, v: tomoao.moao(g, frames=2, burn_in=2, lag_frames=v)),
    ("moao iterations", lambda g, v: tomoao.moao(g, frames=2, burn_in=2, iterations=v)),
    ("moao threads", lambda g, v: tomoao.moao(g, frames=2, burn_in=2, threads=v)),
    ("moao fine_sampling", lambda g, v: tomoao.moao(g, frames=2, burn_in=2, fine_sampling=v)),
    ("moao sim_oversampling",
     lambda g, v: tomoao.moao(g, frames=2, burn_in=2, sim_oversampling=v)),
    ("wind frames", lambda g, v: tomoao.wind(g, frames=v)),
    ("wind burn_in", lambda g, v: tomoao.wind(g, frames=40, burn_in=v)),
    ("wind iterations", lambda g, v: tomoao.wind(g, frames=40, burn_in=2, iterations=v)),
    ("wind threads", lambda g, v: tomoao.wind(g, frames=40, burn_in=2, threads=v)),
    ("wind sim_oversampling",
     lambda g, v: tomoao.wind(g, frames=40, burn_in=2, sim_oversampling=v)),
    ("slodar frames", lambda g, v: tomoao.slodar(g, frames=v)),
    ("slodar realisations", lambda g, v: tomoao.slodar(g, frames=20, realisations=v)),
    ("slodar sim_oversampling",
     lambda g, v: tomoao.slodar(g, frames=20, sim_oversampling=v)),
])
@pytest.mark.parametrize("value", [INT_MAX, INT_MIN, 2**64 - 1, 2**64])
def test_every_integer_argument_is_refused_at_the_limits_of_its_type(name, call, value):
    """No crash and no work: an int argument at INT_MAX or INT_MIN is refused by a check that
    names it (or, for simulate's frames, by numpy's allocation), and one beyond the C types is
    refused by pybind11's conversion."""
    g = tomoao.Geometry("small")
    if value > INT_MAX:
        with pytest.raises(TypeError, match="incompatible"):
            call(g, value)
        return
    with pytest.raises((ValueError, IndexError, MemoryError)) as e:
        call(g, value)
    assert str(value) in str(e.value) or isinstance(e.value, MemoryError), str(e.value)


def test_start_frames_run_their_own_count_and_preconditioner():
    """The cold frame and the first whose history holds every offset are start frames: their
    iterations are start_iterations; the others the frame's count. A bad start preconditioner
    is refused by name."""
    g = tomoao.Geometry("small")
    rec = tomoao.Reconstructor(g, start_iterations=6, start_preconditioner="fd-coarse")
    depth = g.time_offsets_frames[-1]
    starts = []
    for k in range(depth + 3):
        status = rec.reconstruct(frame(g.n_slopes, k))
        assert status["ok"]
        assert status["iterations"] == (6 if status["start_frame"] else 2)
        if status["start_frame"]:
            starts.append((k, status["offsets_used"]))
    assert starts == [(0, 1), (depth, len(g.time_offsets_frames))]
    with pytest.raises(ValueError, match="start_preconditioner: got 'fd_coarse'"):
        tomoao.Reconstructor(g, start_preconditioner="fd_coarse")


def dot_mismatch(op, seed):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(op.shape[1])
    v = rng.standard_normal(op.shape[0])
    au, atv = op.matvec(u), op.rmatvec(v)
    return abs(au @ v - u @ atv) / (np.linalg.norm(au) * np.linalg.norm(v))


def test_operators_pass_the_dot_product_test():
    g = tomoao.Geometry("small")
    for op in (tomoao.ForwardModel(g), tomoao.Laplacian(g), tomoao.NormalOperator(g)):
        assert dot_mismatch(op, 3) < 1e-12


def test_scipy_cg_agrees_with_the_engine_pcg():
    g = tomoao.Geometry("small")
    a = tomoao.NormalOperator(g, threads=1)
    m = tomoao.ForwardModel(g)
    s = np.random.default_rng(5).standard_normal(m.shape[0]) * 1e-6
    b = a.rhs(s)
    engine = a.solve(g, b, rel_tolerance=1e-12)
    assert engine["status"] == "converged"
    op = sla.LinearOperator(a.shape, matvec=a.matvec, rmatvec=a.rmatvec, dtype=np.float64)
    x, info = sla.cg(op, b, tol=1e-12, atol=0.0, maxiter=20000)
    assert info == 0
    assert np.linalg.norm(x - engine["x"]) <= 1e-8 * np.linalg.norm(engine["x"])
    # and both against a dense solve
    dense = np.linalg.solve(a.to_dense(), b)
    assert np.linalg.norm(dense - engine["x"]) <= 1e-8 * np.linalg.norm(dense)


def test_configuration_error_carries_key_value_and_expected():
    with pytest.raises(tomoao.ConfigError) as e:
        tomoao.Geometry("small", ["telescope.diameter_m=-1"])
    assert e.value.key == "telescope.diameter_m"
    assert "-1" in e.value.value
    assert "diameter" in e.value.expected
    assert e.value.key in str(e.value)


def test_the_forward_model_is_g_times_h_per_beam_and_its_parts_pass_the_dot_product_test():
    g = tomoao.Geometry("small")
    m = tomoao.ForwardModel(g)
    dense = m.to_dense()
    assert m.n_beams == g.n_wfs * len(g.time_offsets_frames)
    for b in range(m.n_beams):
        w = m.beam_wfs(b)
        h, grad = m.ray_trace(b), m.gradient(w)
        assert h.shape[1] == g.n_unknowns and grad.shape == (2 * len(g.wfs[w]["valid_index"]),
                                                             h.shape[0])
        assert dot_mismatch(h, b) < 1e-12 and dot_mismatch(grad, b) < 1e-12
        rows = slice(m.beam_slope_offset(b), m.beam_slope_offset(b) + grad.shape[0])
        assert np.allclose(dense[rows], grad.to_dense() @ h.to_dense(), rtol=0, atol=1e-12)
    with pytest.raises(IndexError):
        m.ray_trace(m.n_beams)


def test_noise_weight_is_the_inverse_slope_variance():
    g = tomoao.Geometry("small", ["wfs_defaults.noise.sigma_rad=2e-6"])
    for w in range(g.n_wfs):
        c = tomoao.NoiseWeight(g, w)
        assert c.shape == (2 * len(g.wfs[w]["valid_index"]),) * 2
        assert np.allclose(c.to_dense(), np.eye(c.shape[0]) / 2e-6**2, rtol=1e-12)
    with pytest.raises(IndexError):
        tomoao.NoiseWeight(g, g.n_wfs)


ELONGATED = ("wfs.2.noise={photons: 700, read_noise_e: 1, window_pixels: 8, elongation: "
             "{sodium_altitude_km: 20, sodium_half_width_km: 1, launch_x_m: 1.5, launch_y_m: 1.5}}")


def test_elongated_spots_give_each_subaperture_its_own_2x2_block():
    g = tomoao.Geometry("small", ["wfs_defaults.noise={photons: 700, read_noise_e: 1}", ELONGATED])
    w = g.wfs[2]
    assert w["elongated"] and not g.wfs[0]["elongated"]
    cov = w["noise_covariance"]
    nv = len(w["valid_index"])
    assert cov.shape == (nv, 3)
    # The weight is the inverse of the covariance, block by block, (sx, sy) n_valid apart.
    c = np.zeros((2 * nv, 2 * nv))
    for s, (xx, xy, yy) in enumerate(cov):
        c[np.ix_([s, nv + s], [s, nv + s])] = [[xx, xy], [xy, yy]]
    assert np.allclose(tomoao.NoiseWeight(g, 2).to_dense() @ c, np.eye(2 * nv), atol=1e-9)
    assert abs(cov[:, 1]).max() > 0.1 * cov[:, 0].min()  # spots lie along neither axis
    # The isotropic WFS: sigma^2 on both axes, no correlation.
    assert np.allclose(g.wfs[0]["noise_covariance"], [g.wfs[0]["sigma_rad"] ** 2, 0,
                                                      g.wfs[0]["sigma_rad"] ** 2])


def test_centroider_noise_has_the_configured_covariances():
    g = tomoao.Geometry("small", ["wfs_defaults.noise={photons: 700, read_noise_e: 1}", ELONGATED])
    w = g.wfs[2]
    nv, first = len(w["valid_index"]), w["first_slope"]
    noisy = tomoao.simulate(g, 600, seed=5, noise_draw="pixels")["slopes"]
    clean = tomoao.simulate(g, 600, seed=5, noise=False)["slopes"]
    e = noisy - clean
    ex, ey = e[:, first:first + nv], e[:, first + nv:first + 2 * nv]
    xx, xy, yy = w["noise_covariance"].T
    # Whitened by each subaperture's Cholesky factor, the noise is white with unit variance.
    l11 = np.sqrt(xx)
    l21 = xy / l11
    l22 = np.sqrt(yy - l21**2)
    z1 = ex / l11
    z2 = (ey - l21 * z1) / l22
    assert abs(z1.var() - 1) < 0.05 and abs(z2.var() - 1) < 0.05
    assert abs((z1 * z2).mean()) < 0.05
    with pytest.raises(ValueError, match="noise draw: got 'poisson'"):
        tomoao.simulate(g, 2, noise_draw="poisson")
    with pytest.raises(ValueError, match="no detector model"):
        tomoao.simulate(tomoao.Geometry("small"), 2, noise_draw="pixels")


def test_simulated_telemetry_is_deterministic_and_its_noise_has_the_configured_rms():
    g = tomoao.Geometry("small")
    a = tomoao.simulate(g, 40, seed=3, truth=True)
    assert a["slopes"].shape == (40, g.n_slopes) and a["slopes"].dtype == np.float64
    assert np.allclose(np.diff(a["times_s"]), 1.0 / g.frame_rate_hz)
    grid = a["science_grid"]
    assert a["science_opd"].shape == (40, len(g.science), grid["nx"] * grid["ny"])
    assert np.array_equal(a["slopes"], tomoao.simulate(g, 40, seed=3)["slopes"])
    assert not np.array_equal(a["slopes"], tomoao.simulate(g, 40, seed=4)["slopes"])
    # The geometric part does not depend on the noise: the difference is the noise alone.
    clean = tomoao.simulate(g, 40, seed=3, noise=False)["slopes"]
    sigma = np.array([w["sigma_rad"] for w in g.wfs for _ in range(2 * len(w["valid_index"]))])
    z = (a["slopes"] - clean) / sigma
    assert abs(z.std() - 1.0) < 0.05 and abs(z.mean()) < 0.05
    # The turbulence moves: the true OPD changes from frame to frame.
    assert np.linalg.norm(a["science_opd"][1] - a["science_opd"][0]) > 0
    with pytest.raises(ValueError, match="frames: got 0"):
        tomoao.simulate(g, 0)


TOMO = os.environ.get("TOMO_PROGRAM")  # the tomo program of the same build


def same_summary(py, cli, path="summary"):
    """The Python evaluation against tomo's --json, value for value (timings aside)."""
    if isinstance(cli, dict):
        assert set(py) == set(cli), path
        for k in cli:
            if k != "seconds":
                same_summary(py[k], cli[k], f"{path}.{k}")
    elif isinstance(py, np.ndarray):
        assert py.tolist() == cli, path
    elif isinstance(cli, list):
        assert len(py) == len(cli), path
        for i, (a, b) in enumerate(zip(py, cli)):
            same_summary(a, b, f"{path}[{i}]")
    else:
        assert py == cli, path


@pytest.mark.skipif(TOMO is None, reason="TOMO_PROGRAM not set")
@pytest.mark.parametrize("name, call, args", [
    ("analytic", lambda g: tomoao.analytic(g), []),
    ("moao", lambda g: tomoao.moao(g, frames=10, burn_in=5, radii_arcsec=[0, 10], threads=1),
     ["--frames", "10", "--burn-in", "5", "--radii", "0,10", "--threads", "1"]),
    ("moao", lambda g: tomoao.moao(g, frames=10, burn_in=5, radii_arcsec=[0, 10], threads=1,
                                   strehl_box_arcsec=0.4, ee_box_arcsec=0.2),
     ["--frames", "10", "--burn-in", "5", "--radii", "0,10", "--threads", "1",
      "--strehl-box-arcsec", "0.4", "--ee-box-arcsec", "0.2"]),
    ("wind", lambda g: tomoao.wind(g, frames=40, burn_in=5, delays_ms=[10, 20], threads=1),
     ["--frames", "40", "--burn-in", "5", "--delays-ms", "10,20", "--threads", "1"]),
    ("slodar", lambda g: tomoao.slodar(g, frames=60, realisations=2, altitudes_km=[0, 2, 4]),
     ["--frames", "60", "--realisations", "2", "--altitudes-km", "0,2,4"]),
])
def test_evaluations_return_what_tomo_json_prints(name, call, args):
    import json
    import subprocess
    # (the telemetry does not depend on the thread count, so tomo's --threads 1, which bounds
    # it too, does not change it)
    out = subprocess.run([TOMO, name, "small", "--json"] + args, check=True,
                         capture_output=True, text=True).stdout
    same_summary(call(tomoao.Geometry("small")), json.loads(out))


def test_evaluations_refuse_bad_options_naming_them():
    g = tomoao.Geometry("small")
    with pytest.raises(tomoao.ConfigError, match="radii_arcsec.*given twice") as e:
        tomoao.moao(g, radii_arcsec=[0, 10, 10])
    assert e.value.key.startswith("radii_arcsec")
    with pytest.raises(tomoao.ConfigError, match="precision.*'half'"):
        tomoao.moao(g, precision="half")
    with pytest.raises(tomoao.ConfigError, match="strehl_box_arcsec.*-1"):
        tomoao.moao(g, strehl_box_arcsec=-1)
    with pytest.raises(ValueError, match="noise draw: got 'poisson'"):
        tomoao.moao(g, noise_draw="poisson")
    with pytest.raises(tomoao.ConfigError, match="delays_ms"):
        tomoao.wind(g, frames=40, delays_ms=[1])
    with pytest.raises(tomoao.ConfigError, match="altitudes_km.*expected finite altitudes"):
        tomoao.slodar(g, frames=20, altitudes_km=[3, 1])
    with pytest.raises(tomoao.ConfigError, match="regulariser.*'mmse'"):
        tomoao.analytic(g, regulariser="mmse")


def test_reconstructor_plans_from_a_wisdom_file(tmp_path):
    g = tomoao.Geometry("small")
    wisdom = tmp_path / "small.wisdom"
    a = tomoao.Reconstructor(g, fft_plan="measure", fft_wisdom=str(wisdom), threads=1)
    b = tomoao.Reconstructor(g, fft_wisdom=str(wisdom), threads=1)
    assert wisdom.exists()
    for k in range(4):
        s = frame(g.n_slopes, k)
        a.reconstruct(s)
        b.reconstruct(s)
    # Plans from one wisdom file: the same plans, the same outputs.
    assert a.layers.tobytes() == b.layers.tobytes()
    with pytest.raises(ValueError, match="fft_plan: got 'patient'"):
        tomoao.Reconstructor(g, fft_plan="patient")


def test_everything_public_has_a_docstring():
    def documented(obj, name):
        # pybind11 starts a function's __doc__ with its signature: that alone is no docstring.
        lines = (getattr(obj, "__doc__", "") or "").strip().splitlines()
        if lines and lines[0].startswith(name + "("):
            lines = lines[1:]
        return "".join(lines).strip() != ""

    missing = []
    for name in dir(tomoao):
        if name.startswith("_"):
            continue
        obj = getattr(tomoao, name)
        if not documented(obj, name):
            missing.append(name)
        if isinstance(obj, type) and not issubclass(obj, BaseException):
            for attr, member in vars(obj).items():
                if not attr.startswith("_") and not documented(member, attr):
                    missing.append(f"{name}.{attr}")
    assert not missing, missing


def test_coarse_layer_spacings_reach_fd_coarse():
    """One spacing per layer: the same on every layer is coarse_spacing bit for bit, a mixed
    list gives another solution, and a list of the wrong length or a bad value is refused by
    name."""
    g = tomoao.Geometry("small")
    n_layers = len(g.layers)
    uniform = tomoao.Reconstructor(g, preconditioner="fd-coarse", coarse_spacing=3)
    listed = tomoao.Reconstructor(g, preconditioner="fd-coarse",
                                  coarse_layer_spacings=[3] * n_layers)
    mixed = tomoao.Reconstructor(g, preconditioner="fd-coarse",
                                 coarse_layer_spacings=[2] + [3] * (n_layers - 1))
    for k in range(3):
        for rec in (uniform, listed, mixed):
            assert rec.reconstruct(frame(g.n_slopes, k))["ok"]
    assert uniform.layers.tobytes() == listed.layers.tobytes()
    assert uniform.layers.tobytes() != mixed.layers.tobytes()
    with pytest.raises(ValueError, match=f"coarse_layer_spacings: got {n_layers + 1} values"):
        tomoao.Reconstructor(g, preconditioner="fd-coarse",
                             coarse_layer_spacings=[3] * (n_layers + 1))
    with pytest.raises(ValueError, match=r"coarse_layer_spacings\[0\]: got 1, expected 2"):
        tomoao.Reconstructor(g, preconditioner="fd-coarse",
                             coarse_layer_spacings=[1] * n_layers)
