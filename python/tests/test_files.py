"""The FITS files of tomo simulate and tomo reconstruct read by a real client (astropy): shapes,
types, units and provenance against the JSON summary of the same run, the contents against the
Python module and the C interface, bit for bit, and bad files refused with nothing written."""
import ctypes
import json
import os
import re
import subprocess

import numpy as np
import pytest

import c_interface
import tomoao

astropy_fits = pytest.importorskip("astropy.io.fits")

TOMO = os.environ.get("TOMO_PROGRAM")
LIBTOMO_C = os.environ.get("TOMO_LIBTOMO_C")
pytestmark = pytest.mark.skipif(TOMO is None, reason="TOMO_PROGRAM not set")


def tomo(*args, check=True):
    """Runs tomo with --json --quiet; returns (summary or None, completed process)."""
    p = subprocess.run([TOMO, *args, "--json", "--quiet"], capture_output=True, text=True)
    if check:
        assert p.returncode == 0, p.stderr
    return (json.loads(p.stdout) if p.returncode == 0 else None), p


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    path = tmp_path_factory.mktemp("sim") / "small.fits"
    summary, _ = tomo("simulate", "small", "--frames", "60", "--truth", "--out", str(path))
    return path, summary


def test_simulate_writes_what_its_summary_says(simulated):
    path, s = simulated
    g = tomoao.Geometry("small")
    with astropy_fits.open(path) as f:
        names = [h.name for h in f]
        assert names == ["SLOPES"] + [f"WFS{w + 1}" for w in range(g.n_wfs)] + [
            "SCIENCE", "TRUE_OPD", "TRUE_LAYERS", "LAYERGRID", "CONFIG"]
        h = f["SLOPES"].header
        slopes = f["SLOPES"].data
        assert slopes.dtype == np.dtype(">f4") and slopes.shape == (s["frames"], s["n_slopes"])
        assert h["BUNIT"] == "rad" and h["SLOPEORD"] == "xxyy" and h["FRATE"] == g.frame_rate_hz
        assert h["NSLOPES"] == g.n_slopes and h["NFRAMES"] == 60 and h["NWFS"] == s["n_wfs"]
        assert (h["TOMOVER"], h["TOMOCOMM"], h["CONFIG"]) == (s["version"], s["commit"], "small")
        for w in range(g.n_wfs):
            t = f[f"WFS{w + 1}"]
            assert list(t.data["SUBAP"]) == list(g.wfs[w]["valid_index"])
            assert t.header["FIRST"] == g.wfs[w]["first_slope"]
            assert t.header["NSUBAP"] == g.wfs[w]["n_subapertures"]
            assert t.columns["X_M"].unit == "m"
            nv = len(g.wfs[w]["valid_index"])
            assert list(t.data["XSLOPE"]) == list(range(t.header["FIRST"], t.header["FIRST"] + nv))
        # The slopes and the truth are the Python module's simulation of the same seed, as
        # tomo run's telemetry (float32 slopes, float64 truth).
        sim = tomoao.simulate(g, 60, seed=1, sim_oversampling=2, truth=True)
        assert np.array_equal(slopes, sim["slopes"].astype(np.float32))
        opd = f["TRUE_OPD"]
        assert opd.header["BUNIT"] == "m" and opd.data.shape == (60, len(g.science), 25)
        assert np.array_equal(opd.data, sim["science_opd"])
        assert f["TRUE_LAYERS"].data.shape == (60, g.n_unknowns)
        assert list(f["LAYERGRID"].data["NX"]) == [l["nx"] for l in g.layers]
        yaml = "\n".join(f["CONFIG"].data["LINE"]) + "\n"
        assert yaml == s["resolved_config"] == g.resolved_yaml


def test_simulate_draws_the_centroiders_noise_on_request(tmp_path):
    # --noise-draw pixels: the noise of the centroider on spot images, which the FITS header
    # and the summary say, and which the Python module draws the same; a WFS without a
    # detector model is refused by name and nothing is written.
    sets = ["--set", "wfs_defaults.noise={photons: 700, read_noise_e: 1}", "--set",
            "wfs.2.noise={photons: 700, read_noise_e: 1, window_pixels: 8, elongation: "
            "{sodium_altitude_km: 20, sodium_half_width_km: 1, launch_x_m: 1.5}}"]
    path = tmp_path / "pixels.fits"
    s, _ = tomo("simulate", "small", *sets, "--frames", "20", "--noise-draw", "pixels",
                "--out", str(path))
    assert s["noise_draw"] == "pixels"
    g = tomoao.Geometry("small", [x for x in sets if x != "--set"])
    sim = tomoao.simulate(g, 20, seed=1, noise_draw="pixels")["slopes"]
    with astropy_fits.open(path) as f:
        assert f["SLOPES"].header["NOISEDRW"] == "pixels"
        assert np.array_equal(f["SLOPES"].data, sim.astype(np.float32))
    bad = tmp_path / "bad.fits"
    _, p = tomo("simulate", "small", "--frames", "2", "--noise-draw", "pixels", "--out",
                str(bad), check=False)
    assert p.returncode != 0 and "wfs[0].noise has no detector model" in p.stderr
    assert not bad.exists()


@pytest.mark.skipif(LIBTOMO_C is None, reason="TOMO_LIBTOMO_C not set")
def test_reconstruct_equals_the_c_interface_bit_for_bit(simulated, tmp_path):
    path, _ = simulated
    out = tmp_path / "rec.fits"
    s, _ = tomo("reconstruct", "small", "--slopes", str(path), "--out", str(out),
                "--layers-every", "7")
    g = tomoao.Geometry("small")
    c = c_interface.load(LIBTOMO_C)
    handle = ctypes.c_void_p()
    assert c.tomo_rtc_create_from_file(b"small", None, 0, None, ctypes.byref(handle)) == 0
    try:
        with astropy_fits.open(path) as f_in, astropy_fits.open(out) as f:
            slopes = np.ascontiguousarray(f_in["SLOPES"].data, dtype=np.float32)
            opd, status, layers = f["SCIENCE_OPD"], f["STATUS"].data, f["LAYERS"]
            assert opd.header["BUNIT"] == "m" and opd.data.dtype == np.dtype(">f4")
            assert opd.data.shape == (s["frames"], len(g.science), 25)
            assert opd.header["TOMOCOMM"] == s["commit"] and opd.header["ITER"] == 2
            assert layers.data.shape == (s["layers_written"], g.n_unknowns) == (9, g.n_unknowns)
            assert list(status["FRAME"]) == list(range(60))
            assert set(status["SOLVER"]) == {"iteration_limit"} and set(status["ITER"]) == {2}
            assert status["OFFSETS"][0] == 1 and status["OFFSETS"][-1] == 2
            assert f["STATUS"].columns["LATENCY"].unit == "ms"
            assert np.all(status["LATENCY"] > 0)
            sci = np.empty(25, dtype=np.float32)
            x = np.empty(g.n_unknowns, dtype=np.float32)
            for k in range(60):
                row = np.ascontiguousarray(slopes[k])
                assert c.tomo_rtc_reconstruct(handle, row.ctypes.data, row.size, None) == 0
                assert c.tomo_rtc_science(handle, 0, sci.ctypes.data, sci.size) == 0
                assert sci.tobytes() == opd.data[k, 0].astype(np.float32).tobytes(), f"frame {k}"
                if k % 7 == 0:
                    assert c.tomo_rtc_layers(handle, x.ctypes.data, x.size) == 0
                    assert x.tobytes() == layers.data[k // 7].astype(np.float32).tobytes()
    finally:
        c.tomo_rtc_destroy(handle)


def test_interleaved_slopes_from_another_program_give_the_same_outputs(simulated, tmp_path):
    path, _ = simulated
    g = tomoao.Geometry("small")
    with astropy_fits.open(path) as f:
        native = np.array(f["SLOPES"].data, dtype=np.float32)
    inter = np.empty_like(native)
    for w in g.wfs:
        first, nv = w["first_slope"], len(w["valid_index"])
        inter[:, first:first + 2 * nv:2] = native[:, first:first + nv]
        inter[:, first + 1:first + 2 * nv:2] = native[:, first + nv:first + 2 * nv]
    other = tmp_path / "interleaved.fits"
    hdu = astropy_fits.PrimaryHDU(inter)
    hdu.header["SLOPEORD"] = "xyxy"
    hdu.writeto(other)
    a, b = tmp_path / "a.fits", tmp_path / "b.fits"
    tomo("reconstruct", "small", "--slopes", str(path), "--out", str(a))
    s, _ = tomo("reconstruct", "small", "--slopes", str(other), "--out", str(b))
    assert s["slope_order"] == "xyxy"
    with astropy_fits.open(a) as fa, astropy_fits.open(b) as fb:
        assert fa["SCIENCE_OPD"].data.tobytes() == fb["SCIENCE_OPD"].data.tobytes()


def test_simulate_then_reconstruct_gives_tomo_runs_accuracy(tmp_path):
    # tomo run simulates burn-in + telemetry frames (400 + 200 by default on small) and
    # measures the real-time error against the truth from the burn-in on, every 20 frames.
    run, _ = tomo("run", "small", "--frames", "20")
    path, out = tmp_path / "s.fits", tmp_path / "r.fits"
    tomo("simulate", "small", "--frames", "600", "--truth", "--out", str(path))
    rec, _ = tomo("reconstruct", "small", "--slopes", str(path), "--out", str(out))
    assert rec["accuracy_evaluations"] == run["accuracy_evaluations"]
    assert rec["error_vs_truth_nm"] == run["error_vs_truth_nm"]["realtime"]


@pytest.mark.parametrize("case", ["wrong_count", "int_image", "truncated", "cut_in_a_header",
                                  "not_fits", "missing", "wrong_layout"])
def test_bad_slope_files_are_refused_and_nothing_is_written(simulated, tmp_path, case):
    path, _ = simulated
    bad = tmp_path / f"{case}.fits"
    g = tomoao.Geometry("small")
    if case == "wrong_count":
        tomo("simulate", "small", "--set", "wfs_defaults.subapertures=3", "--frames", "2",
             "--out", str(bad))
        expected = r"slopes per frame .*expects %d" % g.n_slopes
    elif case == "int_image":
        astropy_fits.PrimaryHDU(np.zeros((3, g.n_slopes), dtype=np.int32)).writeto(bad)
        expected = "int32.*expected float32 or float64"
    elif case == "truncated":
        data = path.read_bytes()
        bad.write_bytes(data[:len(data) // 2])  # in the data of an extension
        expected = "truncated"
    elif case == "cut_in_a_header":  # the last extension's header cut: cfitsio cannot see it
        with astropy_fits.open(path) as f:
            start = f.fileinfo(len(f) - 1)["hdrLoc"]
        bad.write_bytes(path.read_bytes()[:start + 1000])
        expected = "truncated or damaged"
    elif case == "not_fits":
        bad.write_text("frame,slope\n0,1e-6\n")
        expected = "not a readable FITS file"
    elif case == "missing":
        expected = "no such file"
    else:  # the same slope count, another valid subaperture (a WFS table that disagrees)
        with astropy_fits.open(path) as f:
            f["WFS1"].data["SUBAP"][0] += 100
            f.writeto(bad)
        expected = "WFS1: valid subaperture 0 is SUBAP"
    out = tmp_path / "out.fits"
    _, p = tomo("reconstruct", "small", "--slopes", str(bad), "--out", str(out), check=False)
    assert p.returncode == 1
    assert re.search(expected, p.stderr), p.stderr
    assert not out.exists() and not (tmp_path / "out.fits.partial").exists()


def test_the_resolved_configuration_gives_the_same_geometry(tmp_path):
    overrides = ["time_offsets.dt_s=[0.02, 0.05]", "science=[{ring: {count: 3, radius_arcsec: 9}}]",
                 "atmosphere.r0_m=0.12"]
    p = subprocess.run([TOMO, "config", "small"] + [a for o in overrides for a in ("--set", o)],
                       capture_output=True, text=True, check=True)
    resolved = tmp_path / "resolved.yaml"
    resolved.write_text(p.stdout)
    a, b = tomoao.Geometry("small", overrides), tomoao.Geometry(str(resolved))
    for key in ("n_unknowns", "n_slopes", "time_offsets_frames", "science", "layers",
                "atmosphere", "telescope", "frame_rate_hz"):
        assert getattr(a, key) == getattr(b, key), key
    for wa, wb in zip(a.wfs, b.wfs):
        assert np.array_equal(wa["valid_index"], wb["valid_index"])
        assert (wa["direction_rad"], wa["range_m"], wa["sigma_rad"]) == (
            wb["direction_rad"], wb["range_m"], wb["sigma_rad"])
    assert b.resolved_yaml == p.stdout  # a fixed point
    info_a, _ = tomo("info", "small", *[x for o in overrides for x in ("--set", o)])
    info_b, _ = tomo("info", str(resolved))
    assert info_a == info_b


def test_moao_pictures_agree_with_its_summary(tmp_path):
    out = tmp_path / "moao.fits"
    s, _ = tomo("moao", "small", "--frames", "12", "--burn-in", "6", "--radii", "0,10",
                "--azimuths", "3", "--out", str(out), "--residual-frame", "4")
    with astropy_fits.open(out) as f:
        assert [h.name for h in f] == ["PSF", "STREHL", "RESIDUAL", "CONFIG"]
        psf, h = f["PSF"].data, f["PSF"].header
        n_dir = len(s["directions"])
        assert psf.shape[:2] == (2, n_dir) and psf.dtype == np.dtype(">f4")
        assert h["WAVELEN"] == s["wavelength_m"] and h["NFRAMES"] == s["frames"]
        assert h["PIXSCALE"] == pytest.approx(h["PIXRAD"] / (np.pi / 180 / 3600))
        table = f["STREHL"].data
        for d, direction in enumerate(s["directions"]):
            assert table["X_ARCSEC"][d] == direction["x_arcsec"]
            assert table["STREHL_S"][d] == direction["strehl_single"]
            assert table["STREHL_M"][d] == direction["strehl_multi"]
            # The long-exposure PSF at zero frequency is the mean of the frames' Strehls.
            centre = psf[:, d, h["CENTREY"], h["CENTREX"]]
            assert centre[0] == pytest.approx(direction["strehl_single"], rel=1e-6)
            assert centre[1] == pytest.approx(direction["strehl_multi"], rel=1e-6)
        res = f["RESIDUAL"]
        assert res.header["BUNIT"] == "m" and res.header["FRAME"] == 4
        pupil = np.isfinite(res.data[0, 0])
        # Parseval: each frame's PSF sums to (PSF pixels) / (pupil points), so does the mean.
        assert psf[0, 0].sum() == pytest.approx(psf.shape[2] * psf.shape[3] / pupil.sum(),
                                                rel=1e-5)
        assert 0 < np.nanstd(res.data[0, 0]) < 1e-5


def test_wind_maps_agree_with_its_summary(tmp_path):
    out = tmp_path / "wind.fits"
    s, _ = tomo("wind", "small", "--frames", "60", "--burn-in", "5", "--delays-ms", "10,20",
                "--out", str(out))
    with astropy_fits.open(out) as f:
        for l, layer in enumerate(s["layers"]):
            corr = f[f"CORR{l + 1}"]
            h = corr.header
            assert h["ALT_M"] == layer["altitude_m"] and h["WIND_X"] == layer["wind_x_ms"]
            assert corr.data.shape == (len(layer["delays_s"]), 2 * (layer["window_nodes"] // 2) + 1,
                                       2 * (layer["window_nodes"] // 2) + 1)
            # The peak of each map is the summary's peak correlation.
            peaks = corr.data.reshape(corr.data.shape[0], -1).max(axis=1)
            assert np.allclose(peaks, layer["peak_correlation"], rtol=1e-6)


def test_an_instruments_mask_and_interleaved_slopes_replay_as_the_native_order(tmp_path):
    # The instrument's own valid subapertures (a FITS mask beside the configuration) and its
    # slope order (x, y per subaperture, in a file that does not state it).
    mask = np.array([[0, 1, 1, 0], [1, 1, 1, 1], [1, 1, 0, 1], [0, 1, 1, 0]], dtype=np.uint8)
    astropy_fits.PrimaryHDU(mask).writeto(tmp_path / "mask.fits")
    base = tomoao.Geometry("small").resolved_yaml
    native_cfg, inter_cfg = tmp_path / "native.yaml", tmp_path / "inter.yaml"
    native_cfg.write_text(base)
    inter_cfg.write_text(base)
    sets = ["--set", "wfs.0.valid_subapertures=mask.fits"]
    info, _ = tomo("info", str(native_cfg), *sets)
    assert info["wfs"][0]["valid_from"] == "map"
    assert info["wfs"][0]["valid_map"] == ["".join(map(str, row)) for row in mask]
    g = tomoao.Geometry(str(native_cfg), ["wfs.0.valid_subapertures=mask.fits"])
    assert list(g.wfs[0]["valid_index"]) == [int(k) for k in np.flatnonzero(mask.ravel())]
    sim = tmp_path / "sim.fits"
    tomo("simulate", str(native_cfg), *sets, "--frames", "30", "--out", str(sim))
    with astropy_fits.open(sim) as f:
        native = np.array(f["SLOPES"].data, dtype=np.float32)
    inter = native.copy()
    for w in g.wfs:
        first, nv = w["first_slope"], len(w["valid_index"])
        inter[:, first:first + 2 * nv:2] = native[:, first:first + nv]
        inter[:, first + 1:first + 2 * nv:2] = native[:, first + nv:first + 2 * nv]
    other = tmp_path / "instrument.fits"
    astropy_fits.PrimaryHDU(inter).writeto(other)  # no SLOPEORD: the configuration's order
    a, b = tmp_path / "a.fits", tmp_path / "b.fits"
    tomo("reconstruct", str(native_cfg), *sets, "--slopes", str(sim), "--out", str(a))
    s, _ = tomo("reconstruct", str(inter_cfg), *sets, "--set", "wfs_defaults.slope_order=xyxy",
                "--slopes", str(other), "--out", str(b))
    assert s["slope_order"] == "configured"
    with astropy_fits.open(a) as fa, astropy_fits.open(b) as fb:
        assert fa["SCIENCE_OPD"].data.tobytes() == fb["SCIENCE_OPD"].data.tobytes()
        assert fa["STATUS"].data["ITER"].tolist() == fb["STATUS"].data["ITER"].tolist()


def test_a_pupil_amplitude_map_from_fits_weights_the_gradients(tmp_path):
    # A pupil amplitude map written by astropy (a spider across the pupil and a graded
    # illumination, 4 pixels per subaperture) sets the valid subapertures by the threshold
    # rule, travels whole in the resolved configuration, and changes the simulated slopes
    # (sim_oversampling 2) of the subapertures the spider crosses and of no other.
    n, m = 4, 4
    y, x = np.mgrid[0:n * m, 0:n * m] + 0.5
    r = np.hypot(x - n * m / 2, y - n * m / 2) / (n * m / 2)
    amplitude = np.where((r <= 1.0) & (r >= 0.15), 0.8 + 0.2 * x / (n * m), 0.0)
    amplitude[:, 7] = 0.0  # the spider: pixel column 7, in subaperture column 1's right cell
    amplitude = amplitude.astype(np.float32)
    astropy_fits.PrimaryHDU(amplitude).writeto(tmp_path / "pupil.fits")
    cfg = tmp_path / "small.yaml"
    cfg.write_text(tomoao.Geometry("small").resolved_yaml)
    sets = ["--set", "wfs_defaults.pupil_amplitude=pupil.fits"]
    info, _ = tomo("info", str(cfg), *sets)
    for w in info["wfs"]:
        assert w["valid_from"] == "amplitude"
        assert w["pupil_amplitude"] == {"side_pixels": n * m, "pixels_per_subaperture": m}
    g = tomoao.Geometry(str(cfg), ["wfs_defaults.pupil_amplitude=pupil.fits"])
    assert np.array_equal(g.wfs[0]["pupil_amplitude"], amplitude)
    # The threshold rule on the map's light: the mean amplitude over the map's maximum.
    light = amplitude.astype(float).reshape(n, m, n, m).mean(axis=(1, 3)) / amplitude.max()
    assert np.array_equal(g.wfs[0]["valid"], (light >= 0.5).astype(np.uint8))
    # The resolved configuration carries the map's values: no other file needed.
    back = tmp_path / "resolved.yaml"
    back.write_text(g.resolved_yaml)
    again = tomoao.Geometry(str(back))
    assert np.array_equal(again.wfs[0]["pupil_amplitude"], g.wfs[0]["pupil_amplitude"])
    assert again.resolved_yaml == g.resolved_yaml
    # The gradient at 2 x 2 cells per subaperture (reconstruction.oversampling 2) of
    # phi = (x^2 + y^2) / 2 is the light centroid of the cells (each cell's Fried gradient is
    # its centre), computed here from the FITS pixels alone.
    os_ = 2
    g2 = tomoao.Geometry(str(cfg), ["wfs_defaults.pupil_amplitude=pupil.fits",
                                    "reconstruction.oversampling=2"])
    w0 = g2.wfs[0]
    grad = tomoao.ForwardModel(g2).gradient(0)
    side = n * os_ + 1
    coords = (np.arange(side) - (side - 1) / 2) * w0["pitch_m"] / os_
    nx, ny = np.meshgrid(coords, coords)
    slopes = grad.matvec((0.5 * (nx ** 2 + ny ** 2)).ravel())
    cells = amplitude.astype(float).reshape(n * os_, m // os_, n * os_, m // os_).sum(axis=(1, 3))
    centres = (np.arange(n * os_) + 0.5 - n * os_ / 2) * w0["pitch_m"] / os_
    nv = len(w0["valid_index"])
    for v, k in enumerate(w0["valid_index"]):
        i, j = k % n, k // n
        a = cells[j * os_:(j + 1) * os_, i * os_:(i + 1) * os_]
        xc = (a.sum(axis=0) * centres[i * os_:(i + 1) * os_]).sum() / a.sum()
        yc = (a.sum(axis=1) * centres[j * os_:(j + 1) * os_]).sum() / a.sum()
        assert slopes[v] == pytest.approx(xc, abs=1e-12)
        assert slopes[nv + v] == pytest.approx(yc, abs=1e-12)
    # The spider moves the centroid of subaperture column 1 by a sixth of a cell (pitch / 12).
    pitch = w0["pitch_m"]
    col1 = [v for v, k in enumerate(w0["valid_index"]) if k % n == 1]
    assert col1 and all(slopes[v] < (1.5 - n / 2) * pitch - 0.05 * pitch for v in col1)
    # tomo simulate at sim_oversampling 2 uses the same weights: its noiseless slopes are those
    # of the engine's G on the sampled truth (tests/sim); here, that the map changes them.
    a_, b_ = tmp_path / "a.fits", tmp_path / "b.fits"
    valid = ["".join(str(v) for v in row) for row in g.wfs[0]["valid"]]
    same = ["--set", "wfs_defaults.valid_subapertures=[" + ",".join(f"'{v}'" for v in valid) + "]",
            "--sim-oversampling", "2"]
    tomo("simulate", str(cfg), *same, "--frames", "2", "--out", str(a_))
    tomo("simulate", str(cfg), *same, *sets, "--frames", "2", "--out", str(b_))
    with astropy_fits.open(a_) as fa, astropy_fits.open(b_) as fb:
        assert not np.array_equal(fa["SLOPES"].data, fb["SLOPES"].data)
        assert fa["SLOPES"].data.shape == fb["SLOPES"].data.shape


def test_outliers_held_frames_and_failed_frames_in_a_replay(simulated, tmp_path):
    # One slope of 1 rad (frame 10), a burst of 0.01 rad garbage (frames 20-24): rejected as
    # outliers, the burst held; counted in STATUS and the summary, exit status 0. Without the
    # outlier test the garbage reaches the solver, whose implausible solutions are refused:
    # those frames failed, and tomo reconstruct says so by its exit status (3), having
    # written the whole file.
    path, _ = simulated
    with astropy_fits.open(path) as f:
        slopes = np.array(f["SLOPES"].data, dtype=np.float32)
    n_slopes = slopes.shape[1]
    slopes[10, 3] = 1.0
    slopes[20:25] = 0.01
    bad = tmp_path / "bad.fits"
    astropy_fits.PrimaryHDU(slopes).writeto(bad)
    out = tmp_path / "out.fits"
    s, _ = tomo("reconstruct", "small", "--slopes", str(bad), "--out", str(out))
    assert s["outlier_subapertures"] == 1 + 5 * n_slopes // 2
    assert s["frames_held"] == 5 and s["frames_not_ok"] == 0
    with astropy_fits.open(out) as f:
        status = f["STATUS"].data
        assert status["OUTLIERS"][10] == 1 and list(status["HELD"][20:25]) == [1] * 5
        assert status["HELD"].sum() == 5 and status["ITER"][20] == 0
        opd = f["SCIENCE_OPD"].data
        assert np.array_equal(opd[20:25], np.repeat(opd[19:20], 5, axis=0))  # held
    failed = tmp_path / "failed.fits"
    s, p = tomo("reconstruct", "small", "--slopes", str(bad), "--out", str(failed),
                "--outlier-sigma", "0", check=False)
    assert p.returncode == 3, p.stderr
    assert "frame(s) failed" in p.stderr
    with astropy_fits.open(failed) as f:
        status = f["STATUS"].data
        assert set(status["SOLVER"][20:25]) == {"implausible"}
        assert status["OUTLIERS"].sum() == 0
        assert np.isfinite(f["SCIENCE_OPD"].data).all()
