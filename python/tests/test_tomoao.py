"""The Python module against the engine: the C interface bit for bit, SciPy's CG against the
engine's PCG, dot-product tests of the operators, and bad input refused with nothing changed."""
import ctypes
import os

import numpy as np
import pytest
import scipy.sparse.linalg as sla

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
    c = ctypes.CDLL(LIBTOMO_C)
    c.tomo_rtc_create_from_file.argtypes = [ctypes.c_char_p, ctypes.c_void_p, ctypes.c_int,
                                            ctypes.c_void_p, ctypes.POINTER(ctypes.c_void_p)]
    c.tomo_rtc_reconstruct.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t,
                                       ctypes.c_void_p]
    c.tomo_rtc_layers.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t]
    c.tomo_rtc_n_unknowns.argtypes = [ctypes.c_void_p]
    c.tomo_rtc_n_unknowns.restype = ctypes.c_size_t
    c.tomo_rtc_destroy.argtypes = [ctypes.c_void_p]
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
    assert rec.frames == 1
    assert rec.layers.tobytes() == before.tobytes()
    # The refused update changed no model: the next frames are those of a reconstructor that
    # never saw the bad calls.
    ref = tomoao.Reconstructor(g)
    ref.reconstruct(frame(g.n_slopes, 0))
    for k in range(1, 4):
        status = rec.reconstruct(frame(g.n_slopes, k))
        assert status["ok"] and not status["model_updated"]
        ref.reconstruct(frame(g.n_slopes, k))
        assert rec.layers.tobytes() == ref.layers.tobytes(), f"frame {k}"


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
