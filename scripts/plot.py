#!/usr/bin/env python3
"""The figures and tables of the docs, from the files that tomo writes.

One subcommand per figure or table; every figure is one PNG written to --out (matplotlib,
Agg backend). The subcommands fall in three groups:

  pictures of one run (FITS files and JSON summaries, docs/pictures.md):
    strehl-map, psf, residual   tomo moao --out FILE.fits
    layers                      tomo simulate --truth and tomo reconstruct --layers-every
    convergence                 tomo converge --json
    transient                   tomo converge --transient-frames N --json
    wind                        tomo wind --out FILE.fits
  the studies behind the docs (the JSON records the study scripts store in docs/figures):
    moao-profiles, moao-tables  scripts/moao_study.sh
    analytic-radius, analytic-steps, analytic-tables, analytic-csv
                                scripts/analytic_study.sh
    convergence                 scripts/convergence_study.sh (one start per PNG)
  JSON plumbing of the study scripts:
    json-record, json-collect

Needs numpy, matplotlib and astropy (Debian: python3-numpy, python3-matplotlib,
python3-astropy) for the figures; the tables and the JSON plumbing need Python alone, and
import nothing else.
"""
import argparse
import json
import math
import re
import sys

# --- Shared helpers ------------------------------------------------------------------------------

ARCSEC = math.pi / (180.0 * 3600.0)  # radians per arcsec


def pyplot():
    """Returns matplotlib.pyplot on the Agg backend (imported on first use)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def fits_module():
    """Returns astropy.io.fits (imported on first use)."""
    from astropy.io import fits

    return fits


def save(fig, out, dpi, limit_kb=150):
    """Writes `fig` to the PNG `out` and closes it.

    A picture over `limit_kb` in full colour (noisy maps and PSFs) is stored with a palette of
    256 colours instead (octree, no dithering); the image subcommands use colour maps of
    IMAGE_LEVELS steps, which such a palette holds without visible loss."""
    import io

    from PIL import Image  # matplotlib's own dependency

    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=dpi, format="png")
    pyplot().close(fig)
    data = buffer.getvalue()
    if len(data) > limit_kb * 1024:
        with Image.open(io.BytesIO(data)) as img:
            small = io.BytesIO()
            img.convert("RGB").quantize(colors=256, method=Image.FASTOCTREE, dither=0).save(
                small, format="PNG", optimize=True)
        data = small.getvalue()
    with open(out, "wb") as f:
        f.write(data)
    print(f"plot.py: wrote {out}", file=sys.stderr)


IMAGE_LEVELS = 64  # colour-map steps of the image subcommands (see save())


def colour_map(name):
    """The matplotlib colour map `name` in IMAGE_LEVELS steps."""
    from matplotlib import colormaps

    return colormaps[name].resampled(IMAGE_LEVELS)


def number(x):
    """A number as jq 1.6 prints it: the shortest text that reads back exactly, integers
    without a decimal point (1, not 1.0), None as null."""
    if x is None:
        return "null"
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    if math.isfinite(x) and x == int(x) and abs(x) < 1e17:
        return str(int(x))
    return repr(float(x))


def jq_round(x, decimals):
    """x rounded as jq's `x * 10^d | round / 10^d`: half away from zero, None kept."""
    if x is None:
        return None
    scale = 10.0**decimals
    y = x * scale
    r = math.floor(abs(y) + 0.5)
    return math.copysign(r, y) / scale


def rounded(x, decimals):
    """`number(jq_round(x, decimals))`; '-' when x is missing."""
    return "-" if x is None else number(jq_round(x, decimals))


def load_json(path):
    """The JSON document in the file `path`."""
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def config_text(hdul):
    """The resolved configuration (YAML text) of a tomo FITS file: its CONFIG extension, or ''."""
    if "CONFIG" not in hdul:
        return ""
    return "\n".join(str(line).rstrip() for line in hdul["CONFIG"].data["LINE"])


def config_value(text, key):
    """The value of a top-level scalar `key: value` of the resolved configuration, or None."""
    m = re.search(rf"^{re.escape(key)}:\s*([^\s#]+)", text, re.MULTILINE)
    return m.group(1) if m else None


def guide_stars(text):
    """The guide stars of a resolved configuration: a list of (x_arcsec, y_arcsec, is_lgs).

    Read with PyYAML when it is there; else the `wfs:` block is parsed directly: one item per
    `- ` line at its top indentation, with the lines below it (tomo writes each WFS in flow
    style, `- {x_rad: ..., y_rad: ..., range_m: ...}`, and a valid-subaperture map below it).
    Empty when the configuration has no such block or cannot be read."""
    try:
        import yaml  # optional

        wfs = (yaml.safe_load(text) or {}).get("wfs") or []
        return [(float(w.get("x_rad", 0.0)) / ARCSEC, float(w.get("y_rad", 0.0)) / ARCSEC,
                 "range_m" in w) for w in wfs if isinstance(w, dict)]
    except ImportError:
        pass
    except Exception:  # an unexpected layout: no guide stars rather than no figure
        return []
    items, inside, indent = [], False, None
    for line in text.splitlines():
        if re.match(r"^\S", line):  # a top-level key
            inside = line.startswith("wfs:")
            continue
        if not inside or not line.strip():
            continue
        m = re.match(r"^(\s*)- ", line)
        if m and (indent is None or len(m.group(1)) == indent):
            indent = len(m.group(1))
            items.append(line)
        elif items:
            items[-1] += "\n" + line
    stars = []
    for item in items:
        x = re.search(r"\bx_rad:\s*([-+0-9.eE]+)", item)
        y = re.search(r"\by_rad:\s*([-+0-9.eE]+)", item)
        stars.append((float(x.group(1)) / ARCSEC if x else 0.0,
                      float(y.group(1)) / ARCSEC if y else 0.0, "range_m:" in item))
    return stars


def int_list(text):
    """'0,3,5' -> [0, 3, 5]."""
    try:
        return [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected integers separated by commas, got '{text}'")


def words(text):
    """'a b  c' or 'a,b,c' -> ['a', 'b', 'c'] (the study scripts pass their lists this way)."""
    return [w for w in re.split(r"[\s,]+", text) if w]


def unique(values):
    """The distinct values in order of first appearance."""
    seen, out = set(), []
    for v in values:
        if v not in seen:
            seen.add(v)
            out.append(v)
    return out


# --- tomo moao --out: Strehl map, PSFs, residuals ------------------------------------------------


class MoaoPictures:
    """The contents of a `tomo moao --out` file (docs/pictures.md): PSF [reconstructor,
    direction, y, x] (0 single, 1 multi time-step), the STREHL table, RESIDUAL [reconstructor,
    direction, y, x] in metres (NaN outside the pupil), and their keywords."""

    def __init__(self, path):
        fits = fits_module()
        with fits.open(path) as f:
            self.psf = f["PSF"].data.astype(float)
            self.psf_header = f["PSF"].header.copy()
            t = f["STREHL"].data
            self.x = t["X_ARCSEC"].astype(float)
            self.y = t["Y_ARCSEC"].astype(float)
            self.strehl = [t["STREHL_S"].astype(float), t["STREHL_M"].astype(float)]
            self.residual_rms = [t["RESID_S"].astype(float), t["RESID_M"].astype(float)]
            self.residual = f["RESIDUAL"].data.astype(float)
            self.residual_header = f["RESIDUAL"].header.copy()
            self.config = config_text(f)
        self.name = self.psf_header.get("CONFIG", "")
        self.wavelength_m = self.psf_header.get("WAVELEN")
        self.frames = self.psf_header.get("NFRAMES")

    @property
    def n_directions(self):
        return len(self.x)

    def label(self, d):
        """A direction's position, e.g. '(100, 0)"'."""
        return f'({self.x[d]:.0f}, {self.y[d]:.0f})"'

    def default_directions(self, most=4):
        """A few directions across the field: per distinct radius, the one nearest the +x
        axis counter-clockwise; at most `most` radii, spread from the centre to the edge."""
        radius = [round(math.hypot(a, b), 6) for a, b in zip(self.x, self.y)]
        best = {}
        for d, r in enumerate(radius):
            angle = math.atan2(self.y[d], self.x[d]) % (2 * math.pi)
            if r == 0.0:
                angle = 0.0
            if r not in best or angle < best[r][0] - 1e-9:
                best[r] = (angle, d)
        chosen = [best[r][1] for r in sorted(best)]
        if len(chosen) > most:
            picks = sorted({round(i * (len(chosen) - 1) / (most - 1)) for i in range(most)})
            chosen = [chosen[i] for i in picks]
        return chosen

    def check_directions(self, directions):
        bad = [d for d in directions if not 0 <= d < self.n_directions]
        if bad:
            sys.exit(f"plot.py: --directions {bad}: the file has directions 0 to "
                     f"{self.n_directions - 1}")


def cmd_strehl_map(a):
    """strehl-map: the Strehl ratio of every direction over the field, single and multi."""
    plt = pyplot()
    import numpy as np

    m = MoaoPictures(a.moao)
    mean_single, mean_multi = float(np.mean(m.strehl[0])), float(np.mean(m.strehl[1]))
    k_sr = mean_multi / mean_single if mean_single > 0 else float("nan")
    print(f"mean Strehl: single {mean_single:.6f}, multi {mean_multi:.6f}; k_SR = {k_sr:.6f}")

    vmax = a.vmax if a.vmax is not None else max(float(np.max(s)) for s in m.strehl)
    stars = guide_stars(m.config)
    extent = max([float(np.max(np.hypot(m.x, m.y)))] + [math.hypot(x, y) for x, y, _ in stars])
    extent = 1.12 * extent if extent > 0 else 1.0
    radii = sorted({round(math.hypot(x, y), 6) for x, y in zip(m.x, m.y)} - {0.0})
    annotate = m.n_directions <= 40

    fig, axes = plt.subplots(1, 2, figsize=(11, 5.4), layout="constrained", sharey=True)
    for which, ax in enumerate(axes):
        for r in radii:
            ax.add_patch(plt.Circle((0, 0), r, fill=False, ls=":", lw=0.7, color="0.6"))
        sc = ax.scatter(m.x, m.y, c=m.strehl[which], cmap="viridis", vmin=0.0, vmax=vmax,
                        s=170, edgecolors="k", linewidths=0.5, zorder=3)
        if annotate:
            for d in range(m.n_directions):
                ax.annotate(f"{m.strehl[which][d]:.2f}", (m.x[d], m.y[d]), xytext=(0, -13),
                            textcoords="offset points", ha="center", va="top", fontsize=7)
        for x, y, lgs in stars:
            ax.plot(x, y, marker="*" if lgs else "^", ms=11, mfc="orange", mec="k", mew=0.6,
                    ls="none", zorder=4)
        ax.set_xlim(-extent, extent)
        ax.set_ylim(-extent, extent)
        ax.set_aspect("equal")
        ax.set_xlabel("x [arcsec]")
        ax.set_title(f"{('single', 'multi')[which]} time-step: mean Strehl "
                     f"{(mean_single, mean_multi)[which]:.3f}")
    axes[0].set_ylabel("y [arcsec]")
    if stars:
        handles = [plt.Line2D([], [], marker="*", ms=11, mfc="orange", mec="k", ls="none"),
                   plt.Line2D([], [], marker="^", ms=9, mfc="orange", mec="k", ls="none")]
        kinds = [any(s[2] for s in stars), any(not s[2] for s in stars)]
        axes[1].legend([h for h, k in zip(handles, kinds) if k],
                       [n for n, k in zip(["LGS", "NGS"], kinds) if k],
                       loc="upper right", fontsize=8, framealpha=0.8)
    fig.colorbar(sc, ax=list(axes), shrink=0.85, label="long-exposure Strehl ratio")
    wave = f" at {m.wavelength_m * 1e6:.2f} um" if m.wavelength_m else ""
    frames = f", {m.frames} frames" if m.frames else ""
    fig.suptitle(f"{m.name}: Strehl over the field{wave}{frames}; "
                 f"k_SR = mean multi / mean single = {k_sr:.3f}")
    save(fig, a.out, a.dpi)


def cmd_psf(a):
    """psf: the long-exposure PSFs of a few directions, single above multi, log scale."""
    plt = pyplot()
    import numpy as np
    from matplotlib.colors import LogNorm

    m = MoaoPictures(a.moao)
    dirs = a.directions if a.directions else m.default_directions()
    m.check_directions(dirs)
    h = m.psf_header
    scale, cx, cy = h["PIXSCALE"], h["CENTREX"], h["CENTREY"]
    ny, nx = m.psf.shape[2:]
    ext = [(-cx - 0.5) * scale, (nx - cx - 0.5) * scale, (-cy - 0.5) * scale,
           (ny - cy - 0.5) * scale]
    norm = LogNorm(vmin=a.floor, vmax=1.0)
    # The pixels are lambda / (2 side dx) with the fine grid's side about the pupil: lambda / D
    # is about two pixels. By default 30 lambda / D either side, or the whole PSF if smaller.
    whole = min(ext[1], -ext[0], ext[3], -ext[2])
    crop = min(a.crop, whole) if a.crop else min(60 * scale, whole)

    n = len(dirs)
    fig, axes = plt.subplots(2, n, figsize=(2.7 * n + 1.3, 5.9), layout="constrained",
                             squeeze=False, sharex=True, sharey=True)
    for col, d in enumerate(dirs):
        peaks = []
        for which in range(2):
            img = m.psf[which, d]
            peak = float(img[cy, cx])
            peaks.append(peak)
            ax = axes[which, col]
            im = ax.imshow(np.clip(img, a.floor, None), origin="lower", extent=ext, norm=norm,
                           cmap=colour_map("magma"), interpolation="nearest")
            ax.set_title(f"{m.label(d)} {('single', 'multi')[which]}: S = {peak:.3f}",
                         fontsize=9)
            ax.set_xlim(-crop, crop)
            ax.set_ylim(-crop, crop)
            if which == 1:
                ax.set_xlabel("x [arcsec]")
            if col == 0:
                ax.set_ylabel(f"{('single', 'multi')[which]} time-step\ny [arcsec]")
        print(f"direction {d} {m.label(d)}: Strehl single {peaks[0]:.6f}, multi {peaks[1]:.6f}")
    fig.colorbar(im, ax=axes.ravel().tolist(), shrink=0.9,
                 label="intensity / perfect PSF peak")
    wave = f" at {m.wavelength_m * 1e6:.2f} um" if m.wavelength_m else ""
    fig.suptitle(f"{m.name}: long-exposure PSF{wave} ({m.frames} frames); "
                 f"S = the centre pixel = the Strehl ratio")
    save(fig, a.out, a.dpi)


def cmd_residual(a):
    """residual: the residual OPD of one frame, single against multi, a few directions."""
    plt = pyplot()
    import numpy as np

    m = MoaoPictures(a.moao)
    dirs = a.directions if a.directions else m.default_directions()
    m.check_directions(dirs)
    h = m.residual_header
    nx, ny, dx, x0, y0 = h["NX"], h["NY"], h["DX_M"], h["X0_M"], h["Y0_M"]
    ext = [x0 - dx / 2, x0 + (nx - 0.5) * dx, y0 - dx / 2, y0 + (ny - 0.5) * dx]

    maps = {}
    for d in dirs:
        for which in range(2):
            r = m.residual[which, d].reshape(ny, nx) * 1e9
            maps[which, d] = r - np.nanmean(r)  # piston: no effect on the Strehl ratio
    # The scale: the 99.5th percentile of |OPD| over the panels, so that a few extreme points
    # do not wash out the rest (the colour bar's ends mark what lies beyond).
    vmax = float(np.nanpercentile(np.abs(np.concatenate([v.ravel() for v in maps.values()])),
                                  99.5))

    n = len(dirs)
    fig, axes = plt.subplots(2, n, figsize=(2.7 * n + 1.3, 5.9), layout="constrained",
                             squeeze=False, sharex=True, sharey=True)
    for col, d in enumerate(dirs):
        rms = []
        for which in range(2):
            v = maps[which, d]
            rms.append(float(np.sqrt(np.nanmean(v**2))))
            ax = axes[which, col]
            im = ax.imshow(v, origin="lower", extent=ext, cmap=colour_map("RdBu_r"),
                           vmin=-vmax, vmax=vmax, interpolation="nearest")
            ax.set_title(f"{m.label(d)} {('single', 'multi')[which]}: {rms[-1]:.0f} nm rms",
                         fontsize=9)
            ax.set_aspect("equal")
            if which == 1:
                ax.set_xlabel("x [m]")
            if col == 0:
                ax.set_ylabel(f"{('single', 'multi')[which]} time-step\ny [m]")
        print(f"direction {d} {m.label(d)}: residual rms single {rms[0]:.3f} nm, "
              f"multi {rms[1]:.3f} nm (frame {h.get('FRAME')}, piston removed)")
    fig.colorbar(im, ax=axes.ravel().tolist(), shrink=0.9, label="residual OPD [nm]",
                 extend="both")
    fig.suptitle(f"{m.name}: residual OPD of evaluated frame {h.get('FRAME')} "
                 f"(piston removed), single above multi time-step")
    save(fig, a.out, a.dpi)


# --- tomo simulate --truth and tomo reconstruct --layers-every: the layers -----------------------


def cmd_layers(a):
    """layers: the reconstructed layers of one frame beside the true ones."""
    plt = pyplot()
    import numpy as np

    fits = fits_module()
    with fits.open(a.simulate) as fs, fits.open(a.reconstruct) as fr:
        if "TRUE_LAYERS" not in fs:
            sys.exit(f"plot.py: {a.simulate} has no TRUE_LAYERS (tomo simulate --truth, with "
                     "the simulated layers the reconstruction layers)")
        if "LAYERS" not in fr:
            sys.exit(f"plot.py: {a.reconstruct} has no LAYERS (tomo reconstruct --layers-every)")
        truth = fs["TRUE_LAYERS"].data.astype(float)
        grid = fs["LAYERGRID"].data
        rec = fr["LAYERS"].data.astype(float)
        every = int(fr["LAYERS"].header["EVERY"])
        grid_rec = fr["LAYERGRID"].data
        name = fr[0].header.get("CONFIG", "")
    for key in ("NX", "NY", "FIRST"):
        if list(grid[key]) != list(grid_rec[key]):
            sys.exit(f"plot.py: the LAYERGRID tables of the two files differ ({key})")

    last = min(rec.shape[0] - 1, (truth.shape[0] - 1) // every)
    row = last if a.frame is None else a.frame // every
    if not 0 <= row <= last:
        sys.exit(f"plot.py: --frame {a.frame}: the files hold frames 0 to {last * every}")
    frame = row * every
    if a.frame is not None and a.frame != frame:
        print(f"plot.py: LAYERS holds every {every}th frame; showing frame {frame}",
              file=sys.stderr)

    n = len(grid)
    fig, axes = plt.subplots(n, 3, figsize=(10.5, 3.0 * n + 0.6), layout="constrained",
                             squeeze=False)
    for l in range(n):
        nx, ny, first = int(grid["NX"][l]), int(grid["NY"][l]), int(grid["FIRST"][l])
        dx, x0, y0 = grid["DX_M"][l], grid["X0_M"][l], grid["Y0_M"][l]
        ext = [x0 - dx / 2, x0 + (nx - 0.5) * dx, y0 - dx / 2, y0 + (ny - 0.5) * dx]
        t = truth[frame, first:first + nx * ny].reshape(ny, nx) * 1e9
        r = rec[row, first:first + nx * ny].reshape(ny, nx) * 1e9
        t, r = t - t.mean(), r - r.mean()
        diff = r - t
        vmax = max(float(np.abs(t).max()), float(np.abs(r).max()))
        corr = float(np.corrcoef(t.ravel(), r.ravel())[0, 1]) if t.std() > 0 and r.std() > 0 \
            else float("nan")
        rms = [float(np.sqrt(np.mean(v**2))) for v in (t, r, diff)]
        print(f"layer {l} ({grid['ALT_M'][l]:.0f} m), frame {frame}: rms true {rms[0]:.3f} nm, "
              f"reconstructed {rms[1]:.3f} nm, difference {rms[2]:.3f} nm; "
              f"correlation {corr:.4f}")
        for col, (v, what) in enumerate(zip((t, r, diff),
                                            ("true", "reconstructed", "reconstructed - true"))):
            ax = axes[l, col]
            im = ax.imshow(v, origin="lower", extent=ext, cmap=colour_map("RdBu_r"),
                           vmin=-vmax, vmax=vmax, interpolation="nearest")
            ax.set_title(f"{grid['ALT_M'][l]:.0f} m, {what}: {rms[col]:.0f} nm rms", fontsize=9)
            ax.set_xlabel("x [m]")
            if col == 0:
                ax.set_ylabel("y [m]")
        fig.colorbar(im, ax=list(axes[l]), shrink=0.9, label="OPD [nm]")
        axes[l, 1].text(0.02, 0.02, f"correlation {corr:.2f}", transform=axes[l, 1].transAxes,
                        fontsize=8, bbox=dict(fc="white", alpha=0.7, lw=0))
    fig.suptitle(f"{name}: the layers at frame {frame}, piston removed "
                 "(one colour scale per layer)")
    save(fig, a.out, a.dpi)


# --- tomo converge --json: convergence curves ----------------------------------------------------


PRECONDITIONERS = ("fd", "fd-coarse", "jacobi", "none")
COLOURS = {"fd": "tab:green", "fd-coarse": "tab:purple", "jacobi": "tab:orange",
           "none": "tab:blue"}


def convergence_series(j, start):
    """The curves of one start ('cold' or 'warm') of a tomo converge summary: a list of
    (label, preconditioner, warm start or None, x, error_nm, iterations_to_1pct)."""
    series = []
    for p in PRECONDITIONERS:
        if p not in j:
            continue
        if start == "cold":
            e = j[p]["cold"]["error_nm"]
            series.append((p, p, None, list(range(len(e))), e,
                           j[p]["cold"].get("iterations_to_1pct")))
        else:
            for mode in ("previous", "advected"):
                if mode in j[p]:
                    e = j[p][mode]["error_nm"]
                    series.append((f"{p}, {mode}", p, mode, list(range(1, len(e) + 1)), e,
                                   j[p][mode].get("iterations_to_1pct")))
    return series


def draw_convergence(ax, j, start, log):
    """One panel of convergence curves; returns the converged error (nm): for the cold start
    that of the cold frames themselves (files from before it was reported: of every frame)."""
    conv = j["converged_error_nm"]
    if start == "cold":
        conv = j.get("cold_converged_error_nm", conv)
    values = [conv]
    for label, p, mode, x, e, to1 in convergence_series(j, start):
        style = "-" if mode in (None, "previous") else "-."
        marker = "o" if mode in (None, "previous") else "s"
        reached = "not reached" if to1 is None else f"1% after {to1}"
        ax.plot(x, e, style, marker=marker, ms=4, color=COLOURS[p], mfc="white" if
                mode == "advected" else COLOURS[p], label=f"{label} ({reached})")
        values += e
    ax.axhline(conv, color="k", ls="--", lw=1.2, label=f"converged ({conv:.0f} nm)")
    ax.axhline(1.01 * conv, color="0.5", ls="-", lw=0.8, label="converged + 1%")
    use_log = log == "yes" or (log == "auto" and max(values) > 3 * min(values))
    if use_log:
        from matplotlib.ticker import LogLocator, NullFormatter, StrMethodFormatter

        ax.set_yscale("log")
        # Within a decade, a label at every multiple of the power of ten; else at 1, 2, 3, 5.
        within = max(values) < 10 * min(values)
        ax.yaxis.set_major_locator(LogLocator(subs=tuple(range(1, 10)) if within else
                                              (1.0, 2.0, 3.0, 5.0)))
        ax.yaxis.set_major_formatter(StrMethodFormatter("{x:g}"))
        ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("iterations from x0 = 0" if start == "cold" else "iterations per frame")
    ax.set_ylabel("rms error [nm]")
    ax.grid(True, which="major", alpha=0.4)
    ax.legend(fontsize=8, loc="upper right")
    if start == "warm":
        ax.xaxis.get_major_locator().set_params(integer=True)
    return conv


def cmd_convergence(a):
    """convergence: error against iterations, cold start and/or warm starts."""
    plt = pyplot()
    j = load_json(a.converge)
    name = a.title or j.get("config", "")
    what = "science error vs truth, piston removed"
    starts = ["cold", "warm"] if a.start == "both" else [a.start]
    titles = {"cold": "cold start", "warm": "warm start"}
    if len(starts) == 1:
        fig, ax = plt.subplots(figsize=(8, 5.6), layout="constrained")
        axes = [ax]
        ax.set_title(f"{name}: {titles[starts[0]]} ({what})", fontsize=11)
    else:
        fig, axes = plt.subplots(1, 2, figsize=(13, 5.4), layout="constrained")
        for ax, s in zip(axes, starts):
            ax.set_title(titles[s])
        fig.suptitle(f"{name}: {what}; {j.get('n_unknowns', '?')} unknowns, offsets "
                     f"{j.get('time_offsets_frames', '?')} frames")
    for ax, s in zip(axes, starts):
        conv = draw_convergence(ax, j, s, a.log)
    print(f"converged error: {conv:.6f} nm")
    for s in starts:
        for label, _, _, _, e, to1 in convergence_series(j, s):
            print(f"{s} {label}: {len(e)} points, last {e[-1]:.3f} nm, iterations to 1%: "
                  f"{'not reached' if to1 is None else to1}")
    save(fig, a.out, a.dpi)


TRANSIENT_BINS = ((0, 50), (50, 100), (100, 200), (200, 300), (300, 500), (500, 1000))


def cmd_transient(a):
    """transient: the real-time reconstructor's error over the converged one's, and over that of
    the run left uninterrupted (where the JSON has it), against frames."""
    plt = pyplot()
    j = load_json(a.converge)
    name = a.title or j.get("config", "")
    runs = [j[p]["transient"] for p in PRECONDITIONERS if p in j and "transient" in j[p]]
    # The reference rows: the converged solution of each frame, and the uninterrupted run.
    refs = [("converged_error_nm", "frames_to_1pct", "converged")]
    if runs and "uninterrupted_error_nm" in runs[0]["start"]:
        refs.append(("uninterrupted_error_nm", "frames_to_1pct_uninterrupted",
                     f"the run uninterrupted for {runs[0]['lead_frames']} more frames"))
    fig, axes = plt.subplots(len(refs), 2, figsize=(13, 5.0 * len(refs)), layout="constrained",
                             sharey="row", squeeze=False)
    titles = {"start": "from a cold start", "update": "after the wind update"}
    for row, (ref, key, what) in enumerate(refs):
        for ax, run in zip(axes[row], ("start", "update")):
            for p in PRECONDITIONERS:
                if p not in j or "transient" not in j[p]:
                    continue
                t = j[p]["transient"]
                r = t[run]
                ratio = [e / c for e, c in zip(r["error_nm"], r[ref])]
                to1 = r[key]
                reached = "not reached" if to1 is None else f"1% from frame {to1}"
                ax.plot(r["frames"], ratio, "-", marker="o", ms=3, color=COLOURS[p],
                        label=f"{p}, {t['iterations_per_frame']} per frame ({reached})")
                bins = []
                for lo, hi in TRANSIENT_BINS:
                    e2 = sum(e * e for f, e in zip(r["frames"], r["error_nm"]) if lo <= f < hi)
                    c2 = sum(c * c for f, c in zip(r["frames"], r[ref]) if lo <= f < hi)
                    bins.append(f"{lo}-{hi} {math.sqrt(e2 / c2):.3f}" if c2 > 0 else f"{lo}-{hi} -")
                print(f"{run} {p}: {len(ratio)} frames, {key} "
                      f"{'not reached' if to1 is None else to1}; error / {what} over frames "
                      + ", ".join(bins))
            ax.axhline(1.0, color="k", ls="--", lw=1.2, label=what)
            ax.axhline(1.01, color="0.5", ls="-", lw=0.8, label="the same + 1%")
            ax.set_title(f"{titles[run]}, against {what}")
            ax.set_xlabel("frames" + (" since the update" if run == "update" else ""))
            ax.grid(True, alpha=0.4)
            ax.legend(fontsize=8, loc="upper right")
        axes[row][0].set_ylabel(f"error / error of {what.split(' for ')[0]} (per evaluated frame)")
    fig.suptitle(f"{name}: the real-time reconstructor (float) against the converged solution "
                 f"of each frame" + (" and the uninterrupted run" if len(refs) > 1 else ""))
    save(fig, a.out, a.dpi)


# --- tomo wind --out: correlation maps -----------------------------------------------------------


def cmd_wind(a):
    """wind: each layer's correlation maps per delay, with the estimated and true shifts."""
    plt = pyplot()
    fits = fits_module()
    with fits.open(a.wind) as f:
        rate = a.frame_rate_hz
        if rate is None:
            value = config_value(config_text(f), "frame_rate_hz")
            if value is None:
                sys.exit(f"plot.py: {a.wind} has no frame_rate_hz in its CONFIG extension: "
                         "give --frame-rate-hz")
            rate = float(value)
        corr = sorted((h for h in f if re.fullmatch(r"CORR\d+", h.name)),
                      key=lambda h: int(h.name[4:]))
        layers = [(h.header.copy(), h.data.astype(float)) for h in corr]
        name = f[0].header.get("CONFIG", "")
    if not layers:
        sys.exit(f"plot.py: {a.wind} has no CORR extensions (tomo wind --out)")

    n_delays = max(d.shape[0] for _, d in layers)
    fig, axes = plt.subplots(len(layers), n_delays, figsize=(2.6 * n_delays + 1.4,
                             2.55 * len(layers) + 0.8), layout="constrained", squeeze=False)
    for l, (h, maps) in enumerate(layers):
        side, c, dx = maps.shape[-1], h["CENTRE"], h["DX_M"]
        ext = [(-c - 0.5) * dx, (side - c - 0.5) * dx, (-c - 0.5) * dx, (side - c - 0.5) * dx]
        vmin, vmax = float(maps.min()), float(maps.max())
        wind = (h["WIND_X"], h["WIND_Y"])
        true = (h["TRUE_X"], h["TRUE_Y"]) if "TRUE_X" in h else None
        print(f"layer {l} ({h['ALT_M']:.0f} m): estimated wind ({wind[0]:.4f}, {wind[1]:.4f}) "
              f"m/s" + (f", true ({true[0]:.4f}, {true[1]:.4f}) m/s" if true else "")
              + f", reliable {bool(h.get('RELIABLE'))}; frame rate {rate:g} Hz")
        for k in range(n_delays):
            ax = axes[l, k]
            if k >= maps.shape[0]:
                ax.axis("off")
                continue
            delay = h[f"DELAY{k + 1}"]
            tau = delay / rate
            im = ax.imshow(maps[k], origin="lower", extent=ext, cmap=colour_map("viridis"),
                           vmin=vmin, vmax=vmax, interpolation="nearest")
            ax.plot(wind[0] * tau, wind[1] * tau, "+", color="red", ms=12, mew=2,
                    label=f"estimated ({wind[0]:.1f}, {wind[1]:.1f}) m/s"
                    + ("" if h.get("RELIABLE", True) else ", not reliable"))
            if true:
                ax.plot(true[0] * tau, true[1] * tau, "x", color="white", ms=9, mew=1.5,
                        label=f"true ({true[0]:.1f}, {true[1]:.1f}) m/s")
            ax.set_xlim(ext[0], ext[1])
            ax.set_ylim(ext[2], ext[3])
            off = [what for what, v in (("estimated", wind), ("true", true)) if v and max(
                abs(v[0] * tau), abs(v[1] * tau)) > ext[1]]
            if off:
                ax.text(0.5, 0.96, " and ".join(off) + " shift off the map", ha="center",
                        va="top", transform=ax.transAxes, fontsize=7, color="white")
            frames = "frame" if delay == 1 else "frames"
            ax.set_title(f"{h['ALT_M']:.0f} m, delay {delay} {frames} ({tau * 1e3:.4g} ms)",
                         fontsize=9)
            if l == len(layers) - 1:
                ax.set_xlabel("shift x [m]")
            if k == 0:
                ax.set_ylabel("shift y [m]")
        axes[l, 0].legend(fontsize=7, loc="lower left", framealpha=0.75)
        fig.colorbar(im, ax=list(axes[l]), shrink=0.9, label="correlation")
    fig.suptitle(f"{name}: correlation maps per layer and delay (1: the zero-delay peak);\n"
                 "+ the shift of the estimated wind, x the true wind's")
    save(fig, a.out, a.dpi)


# --- scripts/moao_study.sh -----------------------------------------------------------------------


def moao_cases(records, cases):
    """The cases of the study: those given, else every configuration in order."""
    return words(cases) if cases else unique(r["config"] for r in records)


def k_sr_over_radii(record):
    """The mean over the radii of the per-radius k_SR (the paper's average)."""
    ks = [f["k_sr"] for f in record["field"] if f.get("k_sr") is not None]
    return sum(ks) / len(ks) if ks else None


def k_sr_at(record, radius):
    """k_SR at one radius of a record, or None."""
    for f in record["field"]:
        if f["radius_arcsec"] == radius:
            return f["k_sr"]
    return None


def moao_tables(records, cases):
    """The Markdown tables of scripts/moao_study.sh (docs/figures/moao_tables.md)."""
    r2 = lambda x: rounded(x, 3)  # noqa: E731
    out = []
    first = records[0]
    out.append(f"<!-- written by scripts/moao_study.sh: tomo moao, {number(first['frames'])} "
               f"frames after {number(first['burn_in'])}, lag {number(first['lag_frames'])} "
               f"frames, {number(first['wavelength_m'] * 1e6)} um, iterations per frame "
               + ", ".join(f"{c} {number(n)}" for c, n in sorted(
                   {r['config']: r['iterations_per_frame'] for r in records}.items()))
               + " -->")
    out.append("")
    out.append("**(a) Strehl over the field, dt = 50 ms** (mean over six azimuths; single / "
               "multi, k_SR; the field row: mean over all directions)")
    out.append("")
    out.append("| radius [arcsec] | "
               + " | ".join(f"{c} single | multi | k_SR" for c in cases) + " |")
    out.append("|---:|" + "---:|---:|---:|" * len(cases))
    study_a = [r for r in records if r["study"] == "a"]
    radii = [f["radius_arcsec"] for f in study_a[0]["field"]] if study_a else []
    for radius in radii + ["field"]:
        line = f"| {number(radius) if radius != 'field' else 'field'} |"
        for c in cases:
            for r in (r for r in study_a if r["config"] == c):
                rows = [r["mean"]] if radius == "field" else \
                    [f for f in r["field"] if f["radius_arcsec"] == radius]
                for x in rows:
                    line += f" {r2(x['strehl_single'])} | {r2(x['strehl_multi'])} | " \
                            f"{r2(x.get('k_sr'))} |"
        out.append(line)
    line = "| k_SR averaged over the radii |"
    for c in cases:
        for r in (r for r in study_a if r["config"] == c):
            line += f" | | {r2(k_sr_over_radii(r))} |"
    out.append(line)
    studies = [("b", "dt [s]"), ("c", "previous steps N (dt_max 0.1 s)"),
               ("d_par", "e_par [m/s]"), ("d_perp", "e_perp [m/s]")]
    for key, label in studies:
        out.append("")
        out.append(f"**({key}) k_SR against {label}**: averaged over the radii (the paper's) / "
                   "of the field's mean Strehls (at 150 and 300 arcsec in brackets)")
        out.append("")
        out.append(f"| {label} | " + " | ".join(cases) + " |")
        out.append("|---:|" + "---:|" * len(cases))
        values = {}
        for r in records:
            if r["study"] == key:
                values.setdefault(float(r["value"]), r["value"])
        for v in (values[x] for x in sorted(values)):
            line = f"| {v} |"
            for c in cases:
                match = [r for r in records
                         if r["config"] == c and r["study"] == key and r["value"] == v]
                if not match:
                    line += " |"
                    continue
                r = match[0]
                line += f" {r2(k_sr_over_radii(r))} / {r2(r['mean'].get('k_sr'))} " \
                        f"({r2(k_sr_at(r, 150))}, {r2(k_sr_at(r, 300))}) |"
            out.append(line)
    return "\n".join(out)


def cmd_moao_tables(a):
    """moao-tables: prints the Markdown tables of the MOAO study."""
    records = load_json(a.study)
    print(moao_tables(records, moao_cases(records, a.cases)))


def cmd_moao_profiles(a):
    """moao-profiles: the Strehl profiles of study (a), one panel per case."""
    plt = pyplot()
    records = load_json(a.study)
    cases = moao_cases(records, a.cases)
    fig, axes = plt.subplots(1, len(cases), figsize=(6 * len(cases), 4.8), layout="constrained",
                             squeeze=False)
    for ax, c in zip(axes[0], cases):
        rec = [r for r in records if r["study"] == "a" and r["config"] == c]
        if not rec:
            ax.set_title(f"{c}: no study (a) record")
            continue
        field = sorted(rec[0]["field"], key=lambda f: f["radius_arcsec"])
        r = [f["radius_arcsec"] for f in field]
        ax.plot(r, [f["strehl_single"] for f in field], "-o", color="red", lw=2,
                label="single")
        ax.plot(r, [f["strehl_multi"] for f in field], "-s", color="blue", lw=2, label="multi")
        ax.set_ylim(0, 1)
        ax.set_xlim(min(r), max(r))
        ax.set_xlabel("field radius [arcsec]")
        ax.set_ylabel("Strehl")
        ax.grid(True, ls=":", alpha=0.6)
        ax.set_title(c)
        twin = ax.twinx()
        ks = [(x, f["k_sr"]) for x, f in zip(r, field) if f.get("k_sr") is not None]
        twin.plot([x for x, _ in ks], [k for _, k in ks], "--+", color="black", lw=1, ms=8,
                  label="k_SR")
        top = max([k for _, k in ks] + [1.0])
        twin.set_ylim(0.8, top + 0.3 * (top - 0.8))  # the top fifth free for the legend
        twin.set_ylabel("k_SR")
        lines = ax.get_lines() + twin.get_lines()
        ax.legend(lines, [x.get_label() for x in lines], loc="upper center", ncol=3)
    dt = f"{rec[0]['time_offsets_s'][1] * 1e3:g} ms" if rec and \
        len(rec[0].get("time_offsets_s", [])) > 1 else "50 ms"
    fig.suptitle(f"tomo moao: H-band Strehl over the field, single (red) vs multi time-step "
                 f"dt = {dt} (blue); k_SR (black, right axis)")
    save(fig, a.out, a.dpi)


# --- scripts/boiling_study.sh -------------------------------------------------------------------


def boiling_records(records, study, atmosphere):
    """The records of one study (wind, dt, auto) and simulated atmosphere (frozen, paper...)."""
    return [r for r in records if r["study"] == study and str(r["atmosphere"]) == atmosphere]


def boiling_atmospheres(records):
    return unique(str(r["atmosphere"]) for r in records)


def boiling_label(atmosphere):
    """A legend's words for a simulated atmosphere: frozen, paper, or an e-folding time."""
    if atmosphere == "frozen":
        return "frozen flow"
    if atmosphere == "paper":
        return "boiling at the paper's rates"
    return f"boiling, e-folding time {atmosphere} s"


def cmd_boiling_tables(a):
    """boiling-tables: the Markdown tables of scripts/boiling_study.sh (stdout)."""
    records = load_json(a.study)
    r3 = lambda x: rounded(x, 3)  # noqa: E731
    out = ["k_SR (multi / single time-step Strehl, mean over the radii, and on axis) against dt,",
           "one past step; `auto`: the dt chosen from the estimated decays (--dt-from-estimate).",
           "", "| atmosphere | dt [ms] | k_SR mean | k_SR on axis | Strehl single on axis |",
           "| --- | --- | --- | --- | --- |"]
    for atm in boiling_atmospheres(records):
        rows = sorted(boiling_records(records, "dt", atm), key=lambda r: r["value"])
        rows += boiling_records(records, "auto", atm)
        for r in rows:
            dt = r["time_offsets_s"][1] * 1e3
            label = f"auto: {dt:g}" if r["study"] == "auto" else f"{dt:g}"
            out.append(f"| {atm} | {label} | {r3(k_sr_over_radii(r))} | {r3(k_sr_at(r, 0.0))} | "
                       f"{r3(next(f['strehl_single'] for f in r['field'] if f['radius_arcsec'] == 0))} |")
    out += ["", "Decay rates of the correlation peaks of the reconstructed layers (tomo wind),",
            "against the simulated rates, and the dt each gives (decay ratio 0.7):", "",
            "| atmosphere | altitude [m] | Cn2 fraction | fitted [1/s] | simulated [1/s] | dt [ms] |",
            "| --- | --- | --- | --- | --- | --- |"]
    for atm in boiling_atmospheres(records):
        for r in boiling_records(records, "wind", atm):
            for l in r["layers"]:
                out.append(f"| {atm} | {l['altitude_m']:g} | {r3(l['cn2_fraction'])} | "
                           f"{r3(l['decay_rate_per_s'])} | "
                           f"{r3(l.get('true_decay_rate_per_s'))} | {r3(l['decay_dt_ms'])} |")
            t = r["time_step"]
            true_dt = r["true_time_step"]["dt_ms"] if r.get("true_time_step") else None
            out.append(f"| {atm} | chosen dt | | | | {r3(t['dt_ms'])} (simulated rates: "
                       f"{r3(true_dt)}) |")
    print("\n".join(out))


def cmd_boiling_study(a):
    """boiling-study: k_SR against dt, frozen and boiling, with the chosen dt marked."""
    plt = pyplot()
    records = load_json(a.study)
    fig, ax = plt.subplots(figsize=(7, 4.8), layout="constrained")
    colours = ["blue", "red", "green", "purple"]
    for atm, colour in zip(boiling_atmospheres(records), colours):
        rows = sorted(boiling_records(records, "dt", atm), key=lambda r: r["value"])
        if rows:
            ax.plot([r["time_offsets_s"][1] * 1e3 for r in rows],
                    [k_sr_over_radii(r) for r in rows], "-o", color=colour,
                    label=boiling_label(atm))
        for r in boiling_records(records, "auto", atm):
            ax.plot([r["time_offsets_s"][1] * 1e3], [k_sr_over_radii(r)], "*", ms=16,
                    color=colour, markeredgecolor="black", label="  dt chosen from the decays")
    ax.axhline(1.0, color="grey", lw=1, ls=":")
    ax.set_xlabel("dt [ms]")
    ax.set_ylabel("k_SR (mean over the radii)")
    ax.grid(True, ls=":", alpha=0.6)
    ax.legend(fontsize="small")
    cases = ", ".join(unique(r["config"] for r in records))
    ax.set_title(f"tomo moao ({cases}): k_SR against dt, frozen and boiling turbulence")
    save(fig, a.out, a.dpi)


# --- scripts/analytic_study.sh -------------------------------------------------------------------


def first(values):
    """The first element of a list (the on-axis direction), or None."""
    return values[0] if values else None


def dig(record, *keys):
    """record[k1][k2]...[0] for a list at the end; None where a key is missing."""
    x = record
    for k in keys:
        if not isinstance(x, dict) or k not in x:
            return None
        x = x[k]
    return first(x) if isinstance(x, list) else x


ANALYTIC_CSV = {
    "radius": [
        ("noise_rad", ("noise_rad",)), ("radius_arcsec", ("radius_arcsec",)),
        ("n_unknowns", ("n_unknowns",)), ("uncorrected_nm", ("sigma_uncorrected_nm",)),
        ("single_tomo_nm", ("single", "sigma_tomo_nm")),
        ("single_geo_nm", ("single", "sigma_geo_nm")),
        ("single_noise_nm", ("single", "sigma_noise_nm")),
        ("multi_tomo_nm", ("multi", "sigma_tomo_nm")),
        ("multi_geo_nm", ("multi", "sigma_geo_nm")),
        ("multi_noise_nm", ("multi", "sigma_noise_nm")),
        ("exact_single_tomo_nm", ("exact_prior", "single", "sigma_tomo_nm")),
        ("exact_single_geo_nm", ("exact_prior", "single", "sigma_geo_nm")),
        ("exact_single_noise_nm", ("exact_prior", "single", "sigma_noise_nm")),
        ("exact_multi_tomo_nm", ("exact_prior", "multi", "sigma_tomo_nm")),
        ("exact_multi_geo_nm", ("exact_prior", "multi", "sigma_geo_nm")),
        ("exact_multi_noise_nm", ("exact_prior", "multi", "sigma_noise_nm")),
        ("seconds", ("seconds",))],
    "steps": [
        ("noise_rad", ("noise_rad",)), ("dt_max_s", ("dt_max_s",)), ("n_steps", ("n_steps",)),
        ("offsets_frames", None),
        ("single_tomo_nm", ("single", "sigma_tomo_nm")),
        ("multi_tomo_nm", ("multi", "sigma_tomo_nm")),
        ("multi_geo_nm", ("multi", "sigma_geo_nm")),
        ("multi_noise_nm", ("multi", "sigma_noise_nm")),
        ("exact_single_tomo_nm", ("exact_prior", "single", "sigma_tomo_nm")),
        ("exact_multi_tomo_nm", ("exact_prior", "multi", "sigma_tomo_nm")),
        ("exact_multi_geo_nm", ("exact_prior", "multi", "sigma_geo_nm")),
        ("exact_multi_noise_nm", ("exact_prior", "multi", "sigma_noise_nm")),
        ("seconds", ("seconds",))],
}


def analytic_csv(records, which):
    """The CSV of one analytic study ('radius' or 'steps'): numbers to 3 decimals."""
    columns = ANALYTIC_CSV[which]
    lines = [",".join(name for name, _ in columns)]
    for r in records:
        cells = []
        for name, keys in columns:
            if keys is None:  # the time offsets, as "0 25 50"
                cells.append(" ".join(number(v) for v in r.get("time_offsets_frames", [])))
                continue
            v = dig(r, *keys)
            if v is None:
                cells.append("")
            elif isinstance(v, (int, float)) and not isinstance(v, bool):
                cells.append(number(jq_round(v, 3)))
            else:
                cells.append(str(v))
        lines.append(",".join(cells))
    return "\n".join(lines)


def cmd_analytic_csv(a):
    """analytic-csv: prints the CSV of the radius or the steps study."""
    print(analytic_csv(load_json(a.json), a.study))


def analytic_noises(records, noises):
    """The noise levels of the study (strings, as the records hold them)."""
    return words(noises) if noises else unique(r["noise_rad"] for r in records)


def analytic_dt(records, dt):
    """The previous step of study (a), as text: given, else the records' second offset."""
    if dt:
        return dt
    offsets = records[0].get("time_offsets_s", []) if records else []
    return number(offsets[1]) if len(offsets) > 1 else "?"


def analytic_tables(radius, steps, noises, steps_list, dt_max, dt):
    """The Markdown tables of scripts/analytic_study.sh (docs/figures/analytic_tables.md)."""
    r1 = lambda x: rounded(x, 1)  # noqa: E731
    out = ["<!-- written by scripts/analytic_study.sh; L^T L regulariser unless marked exact -->"]
    for noise in noises:
        out += ["", f"**(a) sigma_noise = {noise} rad, dt = {dt} s** (nm; single / multi "
                "time-step)", ""]
        out.append("| radius [arcsec] | tomo single | geo single | noise single | tomo multi | "
                   "geo multi | noise multi | tomo single, exact | tomo multi, exact |")
        out.append("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for r in (r for r in radius if r["noise_rad"] == noise):
            cells = [number(r["radius_arcsec"])] + [r1(dig(r, *k)) for k in (
                ("single", "sigma_tomo_nm"), ("single", "sigma_geo_nm"),
                ("single", "sigma_noise_nm"), ("multi", "sigma_tomo_nm"),
                ("multi", "sigma_geo_nm"), ("multi", "sigma_noise_nm"),
                ("exact_prior", "single", "sigma_tomo_nm"),
                ("exact_prior", "multi", "sigma_tomo_nm"))]
            out.append("| " + " | ".join(cells) + " |")
    for noise in noises:
        out += ["", f"**(b) sigma_noise = {noise} rad, 200 arcsec** (sigma_tomo, nm, multi "
                "time-step; exact prior in brackets)", ""]
        out.append("| dt_max [s] | single |" + "".join(f" N = {n} |" for n in steps_list))
        out.append("|---:|---:|" + "---:|" * len(steps_list))
        for dtm in dt_max:
            rows = [r for r in steps
                    if r["noise_rad"] == noise and r["dt_max_s"] == float(dtm)]
            line = f"| {number(float(dtm))} | " \
                   f"{r1(dig(rows[0], 'single', 'sigma_tomo_nm') if rows else None)} |"
            for r in rows:
                line += f" {r1(dig(r, 'multi', 'sigma_tomo_nm'))} " \
                        f"({r1(dig(r, 'exact_prior', 'multi', 'sigma_tomo_nm'))}) |"
            out.append(line)
    return "\n".join(out)


def cmd_analytic_tables(a):
    """analytic-tables: prints the Markdown tables of the analytic studies."""
    radius, steps = load_json(a.radius), load_json(a.steps)
    noises = analytic_noises(radius + steps, a.noises)
    steps_list = words(a.steps_list) if a.steps_list else \
        [number(n) for n in unique(r["n_steps"] for r in steps)]
    dt_max = words(a.dt_max) if a.dt_max else \
        [number(d) for d in unique(r["dt_max_s"] for r in steps)]
    print(analytic_tables(radius, steps, noises, steps_list, dt_max,
                          analytic_dt(radius, a.dt)))


def cmd_analytic_radius(a):
    """analytic-radius: the error terms against the ring radius, one panel per noise."""
    plt = pyplot()
    records = load_json(a.radius)
    noises = analytic_noises(records, a.noises)
    name = records[0].get("name", "analytic") if records else "analytic"
    fig, axes = plt.subplots(1, len(noises), figsize=(5 * len(noises), 4.8),
                             layout="constrained", squeeze=False)
    terms = [("tomo", "^", 2), ("geo", "s", 1), ("noise", "o", 1)]
    for ax, noise in zip(axes[0], noises):
        rows = sorted((r for r in records if r["noise_rad"] == noise),
                      key=lambda r: r["radius_arcsec"])
        x = [r["radius_arcsec"] for r in rows]
        for which, colour, style in (("single", "red", "-"), ("multi", "blue", "--")):
            for term, marker, lw in terms:
                ax.plot(x, [dig(r, which, f"sigma_{term}_nm") for r in rows], style,
                        marker=marker, color=colour, lw=lw, ms=5,
                        mfc=colour if which == "single" else "white",
                        label=f"{term}, {which}")
        ax.set_xlim(0, max(x) if x else 1)
        ax.set_ylim(bottom=0)
        ax.set_xlabel("NGS ring radius [arcsec]")
        ax.set_ylabel("error [nm]")
        ax.set_title(f"slope noise {noise} rad")
        ax.grid(True, ls=":", alpha=0.6)
        ax.legend(loc="upper left", fontsize=9)
    fig.suptitle(f"{name}: on-axis tomographic error (Eq. 2C-1, PTT removed), $L^TL$ "
                 f"regulariser; single (red, solid) vs multi time-step dt = "
                 f"{analytic_dt(records, a.dt)} s (blue, dashed)")
    save(fig, a.out, a.dpi)


def cmd_analytic_steps(a):
    """analytic-steps: sigma_tomo against the number of previous steps, per dt_max."""
    plt = pyplot()
    records = load_json(a.steps)
    noises = analytic_noises(records, a.noises)
    dt_max = [float(d) for d in words(a.dt_max)] if a.dt_max else \
        unique(r["dt_max_s"] for r in records)
    name = records[0].get("name", "analytic") if records else "analytic"
    colours = ["red", "darkgreen", "blue", "magenta", "orange"]
    fig, axes = plt.subplots(1, len(noises), figsize=(5 * len(noises), 4.8),
                             layout="constrained", squeeze=False)
    for ax, noise in zip(axes[0], noises):
        rows = [r for r in records if r["noise_rad"] == noise]
        single = rounded(dig(rows[0], "single", "sigma_tomo_nm") if rows else None, 1)
        top = 1
        for k, dtm in enumerate(dt_max):
            sel = sorted((r for r in rows if abs(r["dt_max_s"] - dtm) < 1e-9),
                         key=lambda r: r["n_steps"])
            n = [r["n_steps"] for r in sel]
            top = max([top] + n)
            ax.plot(n, [dig(r, "multi", "sigma_tomo_nm") for r in sel], "-o", lw=2,
                    color=colours[k % len(colours)], label=f"dt_max = {number(dtm)} s")
        ax.set_xlim(0.5, top + 0.25)
        ax.set_xticks(range(1, top + 1))
        ax.set_ylim(bottom=0)
        ax.set_xlabel("number of previous steps N")
        ax.set_ylabel("sigma_tomo [nm]")
        ax.set_title(f"slope noise {noise} rad (single time-step: {single} nm)")
        ax.grid(True, ls=":", alpha=0.6)
        ax.legend(loc="lower left", fontsize=9, framealpha=1.0)
    fig.suptitle(f"{name} at 200 arcsec: sigma_tomo against the number of previous steps "
                 f"(at dt_max j/N), $L^TL$ regulariser")
    save(fig, a.out, a.dpi)


# --- JSON plumbing of the study scripts ----------------------------------------------------------


def tag_text(text):
    """KEY=VALUE -> (KEY, 'VALUE') (--set: the value as a string)."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got '{text}'")
    return key, value


def tag_json(text):
    """KEY=JSON -> (KEY, parsed JSON) (--set-json: the value as a number, list, ...)."""
    key, value = tag_text(text)
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        raise argparse.ArgumentTypeError(f"'{value}' (in '{text}') is not JSON")


def json_documents(text):
    """Every JSON document in `text`, one after the other (as jq reads a stream)."""
    decoder, docs, i = json.JSONDecoder(), [], 0
    while True:
        while i < len(text) and text[i].isspace():
            i += 1
        if i == len(text):
            return docs
        doc, i = decoder.raw_decode(text, i)
        docs.append(doc)


def cmd_json_record(a):
    """json-record: one JSON object from standard input to one compact line, tagged."""
    docs = json_documents(sys.stdin.read())
    if len(docs) != 1 or not isinstance(docs[0], dict):
        sys.exit("plot.py json-record: expected one JSON object on standard input")
    tags = dict(a.tags or [])
    drop = set(a.drop or []) | set(tags)
    record = {**tags, **{k: v for k, v in docs[0].items() if k not in drop}}
    print(json.dumps(record, separators=(",", ":"), ensure_ascii=False))


def cmd_json_collect(a):
    """json-collect: the JSON documents of the files (or standard input) into one array."""
    docs = []
    for path in a.files or ["-"]:
        if path == "-":
            docs += json_documents(sys.stdin.read())
        else:
            with open(path, encoding="utf-8") as f:
                docs += json_documents(f.read())
    print(json.dumps(docs, indent=2, ensure_ascii=False))


# --- Command line --------------------------------------------------------------------------------


def parser():
    """The argument parser: one subparser per subcommand."""
    fmt = argparse.RawDescriptionHelpFormatter
    p = argparse.ArgumentParser(prog="plot.py", description=__doc__, formatter_class=fmt)
    sub = p.add_subparsers(dest="command", required=True, metavar="SUBCOMMAND")

    def command(name, func, help_, description, out=True):
        s = sub.add_parser(name, help=help_, description=description, formatter_class=fmt)
        s.set_defaults(func=func)
        if out:
            s.add_argument("--out", required=True, help="the PNG to write")
            s.add_argument("--dpi", type=float, default=100, help="resolution (default 100)")
        return s

    s = command("strehl-map", cmd_strehl_map, "Strehl over the field (tomo moao --out)",
                "The long-exposure Strehl ratio of every direction of the STREHL table of a\n"
                "`tomo moao --out` file: single and multi time-step side by side, each direction\n"
                "a marker coloured by its Strehl (one colour bar), the guide stars of the\n"
                "configuration as orange stars (LGS) and triangles (NGS). Prints the mean\n"
                "Strehls and k_SR = mean multi / mean single (the JSON's mean.k_sr).")
    s.add_argument("moao", metavar="MOAO.fits")
    s.add_argument("--vmax", type=float, help="top of the colour scale (default: the largest)")

    s = command("psf", cmd_psf, "long-exposure PSFs (tomo moao --out)",
                "The long-exposure PSFs (primary HDU PSF) of a few directions, single above\n"
                "multi time-step, log scale relative to the perfect PSF's peak, axes in arcsec\n"
                "(PIXSCALE, CENTREX/CENTREY). Each panel's S is the PSF at the centre pixel:\n"
                "the long-exposure Strehl ratio. Prints them.")
    s.add_argument("moao", metavar="MOAO.fits")
    s.add_argument("--directions", type=int_list,
                   help="rows of the STREHL table, e.g. 0,3 (default: on axis and up to three "
                        "more radii, each on the direction nearest the +x axis)")
    s.add_argument("--crop", type=float,
                   help="half-width shown, arcsec (default: 60 pixels, about 30 lambda/D)")
    s.add_argument("--floor", type=float, default=1e-5,
                   help="bottom of the log scale (default 1e-5)")

    s = command("residual", cmd_residual, "residual OPD of one frame (tomo moao --out)",
                "The residual OPD of one evaluated frame (extension RESIDUAL, NaN outside the\n"
                "pupil) of a few directions, single above multi time-step, in nm with the\n"
                "piston removed, one symmetric colour scale. Prints each map's rms.")
    s.add_argument("moao", metavar="MOAO.fits")
    s.add_argument("--directions", type=int_list,
                   help="rows of the STREHL table (default as for psf)")

    s = command("layers", cmd_layers, "reconstructed against true layers",
                "The layers of one frame: the true ones (TRUE_LAYERS of `tomo simulate\n"
                "--truth`), the reconstructed ones (LAYERS of `tomo reconstruct --slopes\n"
                "SIMULATE.fits --layers-every K`) and their difference, one row per layer\n"
                "(reshaped with LAYERGRID), piston removed, one colour scale per layer, nm.\n"
                "Prints each layer's rms values and the correlation of the two.")
    s.add_argument("simulate", metavar="SIMULATE.fits")
    s.add_argument("reconstruct", metavar="RECONSTRUCT.fits")
    s.add_argument("--frame", type=int,
                   help="frame shown (a multiple of EVERY; default: the last in LAYERS)")

    s = command("convergence", cmd_convergence, "convergence curves (tomo converge --json)",
                "The science error against the iterations from a `tomo converge --json`\n"
                "summary: cold start (from x0 = 0) and warm starts (previous and advected, per\n"
                "iterations per frame), one curve per preconditioner, the converged error\n"
                "dashed and converged + 1% (the target of iterations_to_1pct) thin. Also the\n"
                "plots of scripts/convergence_study.sh (--start cold, --start warm).")
    s.add_argument("converge", metavar="CONVERGE.json")
    s.add_argument("--start", choices=["both", "cold", "warm"], default="both",
                   help="which panels (default both, side by side)")
    s.add_argument("--log", choices=["auto", "yes", "no"], default="auto",
                   help="log error axis (auto: when the errors span more than a factor 3)")
    s.add_argument("--title", help="the case's name in the title (default: the JSON's config)")

    s = command("transient", cmd_transient, "transients (tomo converge --transient-frames)",
                "The error of the real-time reconstructor over that of the converged solution,\n"
                "per evaluated frame, from a `tomo converge --transient-frames N --json`\n"
                "summary: from a cold start, and after the wind update, one curve per\n"
                "preconditioner (frames_to_1pct in the legend). Prints frames_to_1pct and the\n"
                "error over the converged one's, in quadrature over the frames of 0-50, 50-100,\n"
                "100-200, 200-300, 300-500 and 500-1000.")
    s.add_argument("converge", metavar="CONVERGE.json")
    s.add_argument("--title", help="the case's name in the title (default: the JSON's config)")

    s = command("wind", cmd_wind, "wind correlation maps (tomo wind --out)",
                "The correlation maps of a `tomo wind --out` file (CORR1..CORRn), one row per\n"
                "layer and one column per delay, shifts in metres (DX_M per pixel), with a\n"
                "red + at the shift the estimated wind predicts (WIND * delay / frame rate)\n"
                "and a white x at the true wind's (TRUE_X/TRUE_Y, simulated runs). The frame\n"
                "rate is the CONFIG extension's frame_rate_hz.")
    s.add_argument("wind", metavar="WIND.fits")
    s.add_argument("--frame-rate-hz", type=float,
                   help="frame rate (default: frame_rate_hz of the CONFIG extension)")

    s = command("moao-profiles", cmd_moao_profiles, "MOAO study (a): Strehl profiles",
                "The Strehl profiles of study (a) of scripts/moao_study.sh: per case, the\n"
                "single (red) and multi (blue) time-step Strehl against the field radius and\n"
                "k_SR on the right axis (docs/figures/moao_study.png).")
    s.add_argument("study", metavar="MOAO_STUDY.json")
    s.add_argument("--cases", help="cases, in order (default: every config in the records)")

    s = command("boiling-study", cmd_boiling_study, "boiling study: k_SR against dt",
                "k_SR against dt of scripts/boiling_study.sh, one line per simulated\n"
                "atmosphere, the dt chosen from the estimated decays as a star\n"
                "(docs/figures/boiling/boiling_study.png).")
    s.add_argument("study", metavar="BOILING_STUDY.json")
    s = command("boiling-tables", cmd_boiling_tables, "boiling study: Markdown tables (stdout)",
                "Prints the tables of scripts/boiling_study.sh: k_SR against dt, and the\n"
                "estimated and simulated decay rates (docs/figures/boiling/boiling_tables.md).",
                out=False)
    s.add_argument("study", metavar="BOILING_STUDY.json")

    s = command("moao-tables", cmd_moao_tables, "MOAO study: Markdown tables (stdout)",
                "Prints the Markdown tables of scripts/moao_study.sh (docs/figures/\n"
                "moao_tables.md): (a) Strehl per radius, (b) k_SR against dt, (c) against the\n"
                "number of previous steps, (d) against the wind errors.", out=False)
    s.add_argument("study", metavar="MOAO_STUDY.json")
    s.add_argument("--cases", help="cases, in order (default: every config in the records)")

    lists = ("the noise levels, as the records hold them (default: all, in order)",
             "the numbers of previous steps of the table's header (default: all)",
             "the dt_max values, s (default: all)",
             "the previous step of study (a), s (default: the records' second offset)")
    s = command("analytic-radius", cmd_analytic_radius, "analytic study (a): error vs radius",
                "Study (a) of scripts/analytic_study.sh: sigma_tomo, sigma_geo and sigma_noise\n"
                "on axis against the NGS ring radius, single (red) and multi (blue) time-step,\n"
                "one panel per noise level (docs/figures/analytic_radius.png).")
    s.add_argument("radius", metavar="ANALYTIC_RADIUS.json")
    s.add_argument("--noises", help=lists[0])
    s.add_argument("--dt", help=lists[3])

    s = command("analytic-steps", cmd_analytic_steps, "analytic study (b): error vs steps",
                "Study (b) of scripts/analytic_study.sh: the multi time-step sigma_tomo at 200\n"
                "arcsec against the number of previous steps, one curve per dt_max, one panel\n"
                "per noise level (docs/figures/analytic_steps.png).")
    s.add_argument("steps", metavar="ANALYTIC_STEPS.json")
    s.add_argument("--noises", help=lists[0])
    s.add_argument("--dt-max", help=lists[2])

    s = command("analytic-tables", cmd_analytic_tables, "analytic studies: Markdown (stdout)",
                "Prints the Markdown tables of scripts/analytic_study.sh (docs/figures/\n"
                "analytic_tables.md) from its two JSON files.", out=False)
    s.add_argument("radius", metavar="ANALYTIC_RADIUS.json")
    s.add_argument("steps", metavar="ANALYTIC_STEPS.json")
    s.add_argument("--noises", help=lists[0])
    s.add_argument("--steps", dest="steps_list", help=lists[1])
    s.add_argument("--dt-max", help=lists[2])
    s.add_argument("--dt", help=lists[3])

    s = command("analytic-csv", cmd_analytic_csv, "analytic study: CSV (stdout)",
                "Prints the CSV of one analytic study (docs/figures/analytic_radius.csv or\n"
                "analytic_steps.csv): one row per record, numbers to 3 decimals.", out=False)
    s.add_argument("study", choices=["radius", "steps"])
    s.add_argument("json", metavar="ANALYTIC_STUDY.json")

    s = command("json-record", cmd_json_record, "one JSON summary to one tagged line",
                "Reads one JSON object (a tomo --json summary) on standard input and prints it\n"
                "on one line, with the tags first, in the order given, and the --drop keys left\n"
                "out: the records of the study scripts.", out=False)
    s.add_argument("--set", dest="tags", action="append", type=tag_text, metavar="KEY=VALUE",
                   help="a tag whose value is a string")
    s.add_argument("--set-json", dest="tags", action="append", type=tag_json,
                   metavar="KEY=JSON", help="a tag whose value is JSON (a number, ...)")
    s.add_argument("--drop", action="append", metavar="KEY", help="a key to leave out")

    s = command("json-collect", cmd_json_collect, "JSON documents to one array",
                "Prints the JSON documents of the files (or of standard input), one after the\n"
                "other, as one indented JSON array: a study's records file.", out=False)
    s.add_argument("files", nargs="*", metavar="FILE", help="files of JSON documents (- : stdin)")
    return p


def main(argv=None):
    args = parser().parse_args(argv)
    try:
        args.func(args)
    except ModuleNotFoundError as e:
        if e.name not in ("numpy", "matplotlib", "astropy", "PIL"):
            raise
        sys.exit(f"plot.py {args.command}: needs {e.name} (Debian: python3-numpy, "
                 "python3-matplotlib, python3-astropy; scripts/setup.sh installs them)")


if __name__ == "__main__":
    main()
