"""scripts/plot.py on files that tomo writes: every figure subcommand on tiny `small` runs
(a PNG that matplotlib reads back, of a sensible size, and per figure a number it printed
checked against the run's JSON summary or the FITS file itself), and the study subcommands
against the tables and CSV stored in docs/figures."""
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

np = pytest.importorskip("numpy")
astropy_fits = pytest.importorskip("astropy.io.fits")
matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
import matplotlib.image  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
PLOT = ROOT / "scripts" / "plot.py"
FIGURES = ROOT / "docs" / "figures"
TOMO = os.environ.get("TOMO_PROGRAM")
needs_tomo = pytest.mark.skipif(TOMO is None, reason="TOMO_PROGRAM not set")

# One thread, passive waits: on a loaded machine OpenMP's spinning threads make these tiny runs
# take minutes instead of a fraction of a second.
TOMO_ENV = {**os.environ, "OMP_NUM_THREADS": "1", "OMP_WAIT_POLICY": "passive"}


def tomo(*args):
    """Runs tomo with --json --quiet; returns its summary."""
    p = subprocess.run([TOMO, *args, "--json", "--quiet"], capture_output=True, text=True,
                       env=TOMO_ENV)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


def plot(*args, check=True):
    """Runs scripts/plot.py; returns the completed process."""
    p = subprocess.run([sys.executable, str(PLOT), *map(str, args)], capture_output=True,
                       text=True)
    if check:
        assert p.returncode == 0, p.stderr
    return p


def read_png(path, min_width=300, min_height=200):
    """Checks that `path` is a PNG matplotlib reads, at least min_width x min_height pixels;
    returns the image (height, width, channels)."""
    path = Path(path)
    assert path.is_file()
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = matplotlib.image.imread(str(path))
    assert img.ndim == 3 and img.shape[2] in (3, 4)
    h, w = img.shape[:2]
    assert min_width <= w <= 4000 and min_height <= h <= 4000, img.shape
    assert img[..., :3].std() > 0.01  # not a blank picture
    return img


def floats(pattern, text):
    """Every match of `pattern` (one group per number) in text, as tuples of floats."""
    return [tuple(float(v) for v in m) if isinstance(m, tuple) else (float(m),)
            for m in re.findall(pattern, text)]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Tiny runs of every tomo subcommand the figures read, on the `small` preset."""
    d = tmp_path_factory.mktemp("plot")
    out = {"dir": d}
    out["moao"] = tomo("moao", "small", "--frames", "20", "--burn-in", "10", "--radii",
                       "0,10,20", "--azimuths", "4", "--threads", "1",
                       "--out", str(d / "moao.fits"))
    tomo("simulate", "small", "--frames", "120", "--truth", "--out", str(d / "sim.fits"))
    tomo("reconstruct", "small", "--slopes", str(d / "sim.fits"), "--out", str(d / "rec.fits"),
         "--layers-every", "10", "--threads", "1")
    out["wind"] = tomo("wind", "small", "--frames", "200", "--burn-in", "20", "--delays-ms",
                       "10,20,40", "--threads", "1", "--out", str(d / "wind.fits"))
    out["converge"] = tomo("converge", "small", "--threads", "1")
    (d / "converge.json").write_text(json.dumps(out["converge"]))
    return out


@needs_tomo
def test_strehl_map_prints_the_summary_k_sr(runs):
    d = runs["dir"]
    p = plot("strehl-map", d / "moao.fits", "--out", d / "strehl.png")
    read_png(d / "strehl.png", 800, 400)
    mean = runs["moao"]["mean"]
    (single, multi, k_sr), = floats(r"single ([0-9.]+), multi ([0-9.]+); k_SR = ([0-9.]+)",
                                    p.stdout)
    assert single == pytest.approx(mean["strehl_single"], abs=1e-6)
    assert multi == pytest.approx(mean["strehl_multi"], abs=1e-6)
    assert k_sr == pytest.approx(mean["k_sr"], abs=1e-6)


@needs_tomo
def test_psf_centre_is_each_direction_strehl(runs):
    d = runs["dir"]
    p = plot("psf", d / "moao.fits", "--directions", "0,1,5", "--out", d / "psf.png")
    read_png(d / "psf.png", 600, 400)
    got = floats(r"direction \d+ .*?: Strehl single ([0-9.]+), multi ([0-9.]+)", p.stdout)
    assert len(got) == 3
    directions = runs["moao"]["directions"]
    for (single, multi), k in zip(got, (0, 1, 5)):
        assert single == pytest.approx(directions[k]["strehl_single"], abs=2e-6)
        assert multi == pytest.approx(directions[k]["strehl_multi"], abs=2e-6)
    # The default choice (one direction per radius) and a direction that is not there.
    plot("psf", d / "moao.fits", "--out", d / "psf_default.png")
    read_png(d / "psf_default.png", 600, 400)
    bad = plot("psf", d / "moao.fits", "--directions", "99", "--out", d / "bad.png",
               check=False)
    assert bad.returncode != 0 and "--directions" in bad.stderr and not (d / "bad.png").exists()


@needs_tomo
def test_residual_rms_is_the_maps(runs):
    d = runs["dir"]
    p = plot("residual", d / "moao.fits", "--directions", "0,3", "--out", d / "residual.png")
    read_png(d / "residual.png", 500, 400)
    got = floats(r"residual rms single ([0-9.]+) nm, multi ([0-9.]+) nm", p.stdout)
    with astropy_fits.open(d / "moao.fits") as f:
        r = f["RESIDUAL"].data.astype(float) * 1e9  # [reconstructor, direction, y, x], nm
    for (single, multi), k in zip(got, (0, 3)):
        assert single == pytest.approx(np.nanstd(r[0, k]), rel=1e-4)
        assert multi == pytest.approx(np.nanstd(r[1, k]), rel=1e-4)
    # NaN outside the pupil: the corners; inside, values.
    assert np.isnan(r[0, 0, 0, 0]) and np.isfinite(r[0, 0, r.shape[2] // 2, r.shape[3] // 2])


@needs_tomo
def test_layers_match_the_truth(runs):
    d = runs["dir"]
    p = plot("layers", d / "sim.fits", d / "rec.fits", "--frame", "100",
             "--out", d / "layers.png")
    read_png(d / "layers.png", 600, 400)
    got = floats(r"frame 100: rms true ([0-9.]+) nm, reconstructed ([0-9.]+) nm, "
                 r"difference [0-9.]+ nm; correlation ([-0-9.]+)", p.stdout)
    with astropy_fits.open(d / "sim.fits") as f:
        truth = f["TRUE_LAYERS"].data[100]
        grid = f["LAYERGRID"].data
    assert len(got) == len(grid) == 2
    for (rms_true, _, corr), row in zip(got, grid):
        t = truth[row["FIRST"]:row["FIRST"] + row["NX"] * row["NY"]] * 1e9
        assert rms_true == pytest.approx(np.std(t), rel=1e-4)
        assert corr > 0.3  # the reconstruction follows the true layer
    # A frame between two rows of LAYERS: the row before, said on standard error.
    p = plot("layers", d / "sim.fits", d / "rec.fits", "--frame", "57", "--out", d / "l57.png")
    assert "showing frame 50" in p.stderr and "frame 50:" in p.stdout


@needs_tomo
def test_convergence_prints_the_converged_error(runs):
    d = runs["dir"]
    j = runs["converge"]
    p = plot("convergence", d / "converge.json", "--out", d / "converge.png")
    read_png(d / "converge.png", 1000, 400)
    (conv,), = floats(r"converged error: ([0-9.]+) nm", p.stdout)
    assert conv == pytest.approx(j["converged_error_nm"], abs=1e-6)
    last = dict(re.findall(r"^(cold \w+|warm \w+, \w+): .*?last ([0-9.]+) nm", p.stdout, re.M))
    assert float(last["cold fd"]) == pytest.approx(j["fd"]["cold"]["error_nm"][-1], abs=1e-3)
    assert float(last["warm jacobi, advected"]) == pytest.approx(
        j["jacobi"]["advected"]["error_nm"][-1], abs=1e-3)
    for start in ("cold", "warm"):  # the study script's plots: one start, 800 x 560
        plot("convergence", d / "converge.json", "--start", start, "--out", d / f"{start}.png")
        assert read_png(d / f"{start}.png").shape[:2] == (560, 800)


@needs_tomo
def test_wind_reads_the_frame_rate_and_the_winds(runs):
    d = runs["dir"]
    p = plot("wind", d / "wind.fits", "--out", d / "wind.png")
    read_png(d / "wind.png", 600, 400)
    got = floats(r"estimated wind \(([-0-9.]+), ([-0-9.]+)\) m/s, true \(([-0-9.]+), "
                 r"([-0-9.]+)\) m/s", p.stdout)
    layers = runs["wind"]["layers"]
    assert len(got) == len(layers) == 2
    for (vx, vy, tx, ty), l in zip(got, layers):
        assert (vx, vy) == pytest.approx((l["wind_x_ms"], l["wind_y_ms"]), abs=1e-4)
        assert (tx, ty) == pytest.approx((l["true_wind_x_ms"], l["true_wind_y_ms"]), abs=1e-4)
    assert "frame rate 100 Hz" in p.stdout  # small's frame_rate_hz, from the CONFIG extension
    p = plot("wind", d / "wind.fits", "--frame-rate-hz", "250", "--out", d / "wind250.png")
    assert "frame rate 250 Hz" in p.stdout


def test_help_names_every_subcommand():
    p = plot("--help")
    for name in ("strehl-map", "psf", "residual", "layers", "convergence", "wind",
                 "moao-profiles", "moao-tables", "analytic-radius", "analytic-steps",
                 "analytic-tables", "analytic-csv", "json-record", "json-collect"):
        assert name in p.stdout
        assert plot(name, "--help").stdout.startswith("usage: plot.py " + name)


def test_json_record_and_collect():
    text = json.dumps({"a": 1, "directions": [1, 2], "b": {"c": 0.5}})
    p = subprocess.run([sys.executable, str(PLOT), "json-record", "--set", "study=a",
                        "--set-json", "value=0.05", "--drop", "directions"], input=text,
                       capture_output=True, text=True, check=True)
    assert p.stdout.count("\n") == 1
    record = json.loads(p.stdout)
    assert list(record) == ["study", "value", "a", "b"]
    assert record == {"study": "a", "value": 0.05, "a": 1, "b": {"c": 0.5}}
    p = subprocess.run([sys.executable, str(PLOT), "json-collect"], input=p.stdout * 2 + "{}",
                       capture_output=True, text=True, check=True)
    assert json.loads(p.stdout) == [record, record, {}]


@pytest.mark.skipif(not (FIGURES / "moao_study.json").is_file(), reason="no stored study")
def test_study_tables_are_the_stored_ones(tmp_path):
    # The tables and CSV in docs/figures are written by these subcommands from the JSON
    # records beside them (the Markdown up to runs of spaces: the tables the jq pipelines
    # wrote before had a doubled one in a header).
    def same_markdown(a, b):
        return re.sub(" +", " ", a) == re.sub(" +", " ", b)

    p = plot("moao-tables", FIGURES / "moao_study.json")
    assert same_markdown(p.stdout, (FIGURES / "moao_tables.md").read_text())
    p = plot("analytic-tables", FIGURES / "analytic_radius.json", FIGURES / "analytic_steps.json")
    assert same_markdown(p.stdout, (FIGURES / "analytic_tables.md").read_text())
    for study in ("radius", "steps"):
        p = plot("analytic-csv", study, FIGURES / f"analytic_{study}.json")
        assert p.stdout == (FIGURES / f"analytic_{study}.csv").read_text()
    plot("moao-profiles", FIGURES / "moao_study.json", "--out", tmp_path / "profiles.png")
    assert read_png(tmp_path / "profiles.png").shape[:2] == (480, 1200)
    plot("analytic-radius", FIGURES / "analytic_radius.json", "--out", tmp_path / "radius.png")
    plot("analytic-steps", FIGURES / "analytic_steps.json", "--out", tmp_path / "steps.png")
    assert read_png(tmp_path / "radius.png").shape[:2] == (480, 1500)
    assert read_png(tmp_path / "steps.png").shape[:2] == (480, 1500)
