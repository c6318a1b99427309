"""The PNG figures of one scenario run (local ENU, metres; images in dB re the image maximum).

Paper-style views (seeds 000 / 001): x across-track on the horizontal axis, y along-track on the vertical axis,
the investigation area drawn as a white-and-black dashed rectangle, truth outlines over the image. Every
function takes plain arrays / dataclasses, writes one PNG (matplotlib's Agg canvas through `Figure`, so no
global pyplot state is touched) and returns its path.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import patheffects
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Rectangle

from gprsar.image import Image3D
from gprsar.scene import Target
from scenarios.report_md import method_name, pscr_methods

DPI = 110
IMAGE_CMAP = "viridis"
MASK_GREY = "0.6"
_Z_CHUNK = 32  # z slices per chunk when reducing a large 3D image
_TEXT_STROKE = [patheffects.withStroke(linewidth=2.0, foreground="black")]
_FLIGHT_COLOURS = ("tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:cyan", "tab:olive")


# ----------------------------------------------------------------------------------------------------------------
# checks and small helpers
# ----------------------------------------------------------------------------------------------------------------

def _check_area(area: Sequence[float]) -> tuple[float, float, float, float]:
    try:
        x0, x1, y0, y1 = (float(v) for v in area)
    except (TypeError, ValueError):
        raise ValueError(f"area must be (x_min, x_max, y_min, y_max) in metres, got {area!r}") from None
    if not (math.isfinite(x0 + x1 + y0 + y1) and x1 > x0 and y1 > y0):
        raise ValueError(f"area must be finite with x_max > x_min and y_max > y_min, got {area!r}")
    return x0, x1, y0, y1


def _check_image(image: Image3D) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x, y, z = (np.asarray(a, dtype=np.float64) for a in (image.x, image.y, image.z))
    shape = (x.size, y.size, z.size)
    if np.shape(image.data) != shape:
        raise ValueError(f"Image3D.data has shape {np.shape(image.data)}, expected {shape} from its x, y, z axes")
    if min(shape) < 1:
        raise ValueError(f"Image3D is empty (shape {shape})")
    for name, a in (("x", x), ("y", y), ("z", z)):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"Image3D.{name} has non-finite values")
        if a.size > 1 and not (np.all(np.diff(a) > 0) or np.all(np.diff(a) < 0)):
            raise ValueError(f"Image3D.{name} must be strictly monotonic")
    if image.mask is not None and np.shape(image.mask) != shape[:2]:
        raise ValueError(f"Image3D.mask has shape {np.shape(image.mask)}, expected {shape[:2]}")
    return x, y, z


def _mask(image: Image3D) -> np.ndarray | None:
    return None if image.mask is None else np.asarray(image.mask, dtype=bool)


def _image_peak(image: Image3D) -> float:
    """Largest |reflectivity| of the image over its supported pixels (chunked over z to bound memory)."""
    data, mask = image.data, _mask(image)
    peak = 0.0
    for k0 in range(0, data.shape[2], _Z_CHUNK):
        mag = np.abs(np.asarray(data[:, :, k0:k0 + _Z_CHUNK]))
        if not np.all(np.isfinite(mag)):
            raise ValueError("Image3D.data has non-finite values")
        if mask is not None:
            mag = mag[mask]
        if mag.size:
            peak = max(peak, float(mag.max()))
    return peak


def _max_projection(image: Image3D) -> np.ndarray:
    """max_z |reflectivity| [nx, ny] (chunked over z)."""
    data = image.data
    out = np.zeros(data.shape[:2], dtype=np.float64)
    for k0 in range(0, data.shape[2], _Z_CHUNK):
        np.maximum(out, np.abs(np.asarray(data[:, :, k0:k0 + _Z_CHUNK])).max(axis=2), out=out)
    if not np.all(np.isfinite(out)):
        raise ValueError("Image3D.data has non-finite values")
    return out


def _to_db(mag: np.ndarray, ref: float, db_range: float) -> np.ndarray:
    """20 log10(mag / ref) [dB] clipped to [-db_range, 0]."""
    if ref <= 0.0:
        return np.full(mag.shape, -db_range)
    with np.errstate(divide="ignore"):
        return np.clip(20.0 * np.log10(np.maximum(mag, 0.0) / ref), -db_range, 0.0)


def _check_db_range(db_range: float) -> float:
    if not (isinstance(db_range, (int, float)) and math.isfinite(db_range) and db_range > 0):
        raise ValueError(f"db_range must be a positive number of dB, got {db_range!r}")
    return float(db_range)


def _cell_edges(centres: np.ndarray) -> np.ndarray:
    """Pixel edges of a monotonic axis of pixel centres (half a step beyond the ends)."""
    c = np.asarray(centres, dtype=np.float64)
    if c.size == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


def _show_map(ax: Axes, h: np.ndarray, v: np.ndarray, values_hv: np.ndarray, **kw: Any):
    """Draw values [nh, nv] over pixel-centre axes h (horizontal) and v (vertical): imshow if regular."""
    he, ve = _cell_edges(h), _cell_edges(v)
    regular = all(a.size < 3 or np.allclose(np.diff(a), np.diff(a)[0], rtol=1e-3, atol=0) for a in (h, v))
    img = values_hv.T
    if regular:
        # imshow wants rows from bottom (origin lower) and increasing axes; flip decreasing ones
        if h[-1] < h[0]:
            img, he = img[:, ::-1], he[::-1]
        if v[-1] < v[0]:
            img, ve = img[::-1, :], ve[::-1]
        return ax.imshow(img, origin="lower", extent=(he[0], he[-1], ve[0], ve[-1]), aspect="auto",
                         interpolation="nearest", **kw)
    return ax.pcolormesh(he, ve, img, shading="flat", **kw)


def _image_cmap(name: str = IMAGE_CMAP):
    import matplotlib

    return matplotlib.colormaps[name].with_extremes(bad=MASK_GREY)


def _draw_area(ax: Axes, area: tuple[float, float, float, float], label: str | None = "area") -> None:
    """Area rectangle as in seed 001 Fig. 15: white solid under black dashed."""
    x0, x1, y0, y1 = area
    xs, ys = [x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0]
    ax.plot(xs, ys, "-", color="white", lw=2.0, zorder=4)
    ax.plot(xs, ys, "--", color="black", lw=1.2, zorder=5, label=label)


def _footprint_artist(t: Target, **style: Any):
    """Patch of the target's horizontal footprint (circle or yawed rectangle), None for a zero-size target."""
    if t.shape in ("disk", "sphere") or (t.shape == "cylinder" and t.length <= 0):
        r = t.diameter / 2.0
        return Circle((t.x, t.y), r, fill=False, **style) if r > 0 else None
    a, b = (t.length, t.diameter) if t.shape == "cylinder" else (t.length, t.width)
    if not (a > 0 and b > 0):
        return None
    return Rectangle((t.x - a / 2.0, t.y - b / 2.0), a, b, angle=t.yaw_deg, rotation_point="center", fill=False,
                     **style)


def _target_name(t: Target) -> str:
    return t.id or t.label


def _draw_footprint(ax: Axes, t: Target, *, solid: bool, color: str = "white", label_it: bool = True) -> None:
    style = dict(edgecolor=color, lw=1.4 if solid else 0.9, ls="-" if solid else "--", zorder=6)
    patch = _footprint_artist(t, **style)
    if patch is None:
        ax.plot([t.x], [t.y], "x", color=color, ms=6, zorder=6)
    else:
        ax.add_patch(patch)
    if label_it:
        _, hy = t.footprint_half_extents()
        ax.text(t.x, t.y + hy + 0.02, _target_name(t), color=color, fontsize=7, ha="center", va="bottom",
                zorder=7, path_effects=_TEXT_STROKE, alpha=1.0 if solid else 0.8)


def _target_z_range(t: Target) -> tuple[float, float]:
    """(z_bottom, z_top) [m] of the target, ENU (negative below the surface)."""
    return -(t.depth + t.vertical_extent()), -t.depth


def _grid_step(a: np.ndarray) -> float:
    return float(np.median(np.abs(np.diff(a)))) if a.size > 1 else 0.0


def _save(fig: Figure, path: str | Path) -> Path:
    out = Path(path)
    if out.suffix.lower() != ".png":
        raise ValueError(f"figure path {str(out)!r} must end in .png")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI)
    return out


def _set_xy_axes(ax: Axes) -> None:
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x across-track [m]")
    ax.set_ylabel("y along-track [m]")


def _xy_panel_size(width_m: float, length_m: float, panel_w: float = 3.2) -> tuple[float, float]:
    """(width, height) [in] of a plan-view panel whose aspect follows the area, clipped to a readable range."""
    h = panel_w * length_m / width_m
    h = min(max(h, 2.4), 7.5)
    w = min(max(h * width_m / length_m, 2.6), 6.0)
    return w, h


# ----------------------------------------------------------------------------------------------------------------
# flight
# ----------------------------------------------------------------------------------------------------------------

def plot_planned_vs_flown(plan, flown_xy: np.ndarray, area: Sequence[float], path: str | Path,
                          measured_xy: np.ndarray | None = None, *, title: str | None = None) -> Path:
    """PNG of the planned sweeps, the flown path [K, 2] and optionally the measurement positions [M, 2] (ENU m)."""
    area_t = _check_area(area)
    flown = np.asarray(flown_xy, dtype=np.float64)
    if flown.ndim != 2 or flown.shape[1] != 2:
        raise ValueError(f"flown_xy must have shape [K, 2] (x, y), got {flown.shape}")
    if measured_xy is not None:
        meas = np.asarray(measured_xy, dtype=np.float64)
        if meas.ndim != 2 or meas.shape[1] != 2:
            raise ValueError(f"measured_xy must have shape [M, 2] (x, y), got {meas.shape}")
    sweeps = tuple(plan.sweeps)
    pts = [flown.reshape(-1, 2)] + [np.array([[s.x, s.y_start], [s.x, s.y_end]]) for s in sweeps]
    allp = np.concatenate([p for p in pts if p.size] + [np.array([[area_t[0], area_t[2]], [area_t[1], area_t[3]]])])
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    pad = 0.05 * max(hi[0] - lo[0], hi[1] - lo[1], 0.5)
    w, h = _xy_panel_size(hi[0] - lo[0] + 2 * pad, hi[1] - lo[1] + 2 * pad, panel_w=4.2)
    fig = Figure(figsize=(max(w + 0.8, 4.8), h + 1.6), layout="constrained")
    ax = fig.add_subplot()
    flights = sorted({int(getattr(s, "flight", 0)) for s in sweeps})

    def tab(i: int) -> str:
        return _FLIGHT_COLOURS[i % len(_FLIGHT_COLOURS)]
    for prev, s in zip((None,) + sweeps[:-1], sweeps):
        if prev is not None and int(prev.flight) == int(s.flight):
            ax.plot([prev.x, s.x], [prev.y_end, s.y_start], ":", color="0.55", lw=0.8, zorder=1)
    for s in sweeps:
        c = tab(flights.index(int(s.flight)))
        ax.plot([s.x, s.x], [s.y_start, s.y_end], "--", color=c, lw=1.2, zorder=2)
        ym = 0.5 * (s.y_start + s.y_end)
        ax.annotate("", xy=(s.x, ym + 0.05 * s.direction * max(s.length, 0.2)), xytext=(s.x, ym),
                    arrowprops=dict(arrowstyle="->", color=c, lw=1.2), zorder=2)
    if flown.shape[0]:
        ax.plot(flown[:, 0], flown[:, 1], "-", color="tab:orange", lw=0.9, zorder=3)
    if measured_xy is not None and meas.shape[0]:
        stride = max(1, meas.shape[0] // 20000)
        ax.plot(meas[::stride, 0], meas[::stride, 1], ".", color="tab:red", ms=3.5, mew=0, zorder=3.5,
                rasterized=True)
    _draw_area(ax, area_t)
    handles = [Line2D([], [], ls="--", color="tab:blue", label=f"planned sweeps ({len(sweeps)})"),
               Line2D([], [], ls="-", color="tab:orange", label="flown path")]
    if len(flights) > 1:
        handles = [Line2D([], [], ls="--", color=tab(i), label=f"flight {f + 1} sweeps")
                   for i, f in enumerate(flights)] + handles[1:]
    if measured_xy is not None:
        handles.append(Line2D([], [], ls="", marker=".", color="tab:red", label="measurement positions"))
    handles.append(Line2D([], [], ls="--", color="black", label="investigation area"))
    fig.legend(handles=handles, loc="outside lower center", ncols=2, fontsize=8, frameon=False)
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    _set_xy_axes(ax)
    ax.set_title(title or f"{plan.scheme}: planned vs flown path")
    return _save(fig, path)


def plot_flight_profile(log, plan, path: str | Path, *, title: str | None = None) -> Path:
    """PNG of the flown height above ground [m] and the along-track tilt [deg] / cross-track error [cm] vs time."""
    from sim.flight.realism import along_track_tilt

    t = np.asarray(log.t, dtype=np.float64)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"the flight log needs at least two samples, got {t.size}")
    on = np.asarray(log.on_sweep, dtype=bool)
    fig = Figure(figsize=(11.0, 4.2), layout="constrained")
    ax_h, ax_t = fig.subplots(1, 2)
    h_on = np.where(on, log.height_agl_true, np.nan)
    ax_h.plot(t, log.height_agl_true, color="0.7", lw=0.6, label="true AGL (all)")
    ax_h.plot(t, h_on, color="tab:red", lw=0.8, label=f"true AGL on sweeps (std {np.nanstd(h_on) * 100:.1f} cm)")
    ax_h.plot(t, log.est_height_agl, color="tab:blue", lw=0.5, ls=":", label="estimated AGL")
    ax_h.axhline(plan.height_agl, color="k", lw=0.8, ls="--", label=f"planned {plan.height_agl:g} m")
    ax_h.set_xlabel("t [s]")
    ax_h.set_ylabel("height above ground [m]")
    ax_h.legend(fontsize=7)
    tilt = np.degrees(along_track_tilt(log))
    for d, c, lab in ((1, "tab:orange", "forward"), (-1, "tab:purple", "backward")):
        m = on & (np.asarray(log.direction) == d)
        mean = float(np.mean(tilt[m])) if m.any() else float("nan")
        ax_t.plot(t[m], tilt[m], ".", ms=1.0, color=c, label=f"{lab} (mean {mean:.2f} deg)")
    ax_c = ax_t.twinx()
    ax_c.plot(t, log.cross_track_error() * 100.0, color="0.4", lw=0.5)
    ax_c.set_ylabel("cross-track error [cm]", color="0.4")
    ax_t.set_xlabel("t [s]")
    ax_t.set_ylabel("along-track tilt towards +y [deg]")
    ax_t.legend(fontsize=7, loc="upper left")
    fig.suptitle(title or f"{plan.scheme}: flown height and attitude", fontsize=10)
    return _save(fig, path)


def plot_samples_per_cell(counts: np.ndarray, area: Sequence[float], cell_across: float, cell_along: float,
                          path: str | Path, title: str = "samples per cell") -> Path:
    """PNG of the samples-per-cell map [n_across, n_along] and the sampled cells (seed 001 Fig. 15 c-f)."""
    from sim.coverage import cell_edges

    area_t = _check_area(area)
    c = np.asarray(counts)
    if c.ndim != 2:
        raise ValueError(f"counts must be a 2D array [n_across, n_along], got shape {c.shape}")
    if not np.all(np.isfinite(c)) or np.any(c < 0):
        raise ValueError("counts must be finite and >= 0")
    ex, ey = cell_edges(area_t, cell_along, cell_across)
    if c.shape != (ex.size - 1, ey.size - 1):
        raise ValueError(f"counts has shape {c.shape} but the grid of area {area_t} with cells {cell_across} m "
                         f"across x {cell_along} m along has {(ex.size - 1, ey.size - 1)} cells")
    cov = 100.0 * np.count_nonzero(c) / c.size
    w, h = _xy_panel_size(ex[-1] - ex[0], ey[-1] - ey[0])
    fig = Figure(figsize=(2 * w + 2.2, h + 1.1), layout="constrained")
    ax0, ax1 = fig.subplots(1, 2, sharey=True)
    import matplotlib
    from matplotlib.colors import BoundaryNorm, ListedColormap, Normalize

    c_max = int(math.ceil(float(c.max())))
    if c_max <= 12 and np.all(c == np.round(c)):  # few integer levels: one colour per count
        norm = BoundaryNorm(np.arange(-0.5, max(c_max, 1) + 1.0), matplotlib.colormaps["viridis"].N)
        ticks = np.arange(0, max(c_max, 1) + 1)
    else:
        norm, ticks = Normalize(0.0, max(float(c.max()), 1.0)), None
    im = ax0.pcolormesh(ex, ey, c.T, cmap="viridis", norm=norm, shading="flat")
    cb = fig.colorbar(im, ax=ax0, shrink=0.85, ticks=ticks)
    cb.set_label("samples per cell")
    sampled = ListedColormap([matplotlib.colormaps["cividis"](0.0), matplotlib.colormaps["cividis"](1.0)])
    ax1.pcolormesh(ex, ey, (c.T > 0).astype(float), cmap=sampled, vmin=0, vmax=1, shading="flat")
    for ax in (ax0, ax1):
        _draw_area(ax, area_t, label=None)
        _set_xy_axes(ax)
    ax1.set_ylabel("")
    ax0.set_title(f"{title}\nmean {c.mean():.2f}, std {c.std():.2f}, max {c.max():g}", fontsize=9)
    ax1.set_title(f"sampled cells (yellow)\ncoverage {cov:.1f} %", fontsize=9)
    return _save(fig, path)


# ----------------------------------------------------------------------------------------------------------------
# image
# ----------------------------------------------------------------------------------------------------------------

def depth_slices(targets: Sequence[Target], dz: float) -> list[tuple[float, list[Target]]]:
    """Slice heights z [m] (= -depth) at the distinct target depths, depths within dz [m] merged, deepest last."""
    if not dz >= 0:
        raise ValueError(f"dz must be >= 0, got {dz}")
    groups: list[list[Target]] = []
    for t in sorted(targets, key=lambda t: t.depth):
        if groups and t.depth - groups[-1][0].depth <= dz + 1e-12:
            groups[-1].append(t)
        else:
            groups.append([t])
    return [(-float(np.mean([t.depth for t in g])), g) for g in groups]


def plot_horizontal_cuts(image: Image3D, targets: Sequence[Target], path: str | Path,
                         z_values: Sequence[float] | None = None, db_range: float = 30.0, *,
                         area: Sequence[float] | None = None, title: str | None = None) -> Path:
    """PNG of horizontal slices (one per distinct target depth, or at z_values [m]) in dB re the image max."""
    x, y, z = _check_image(image)
    db_range = _check_db_range(db_range)
    targets = list(targets)
    dz = _grid_step(z)
    if z_values is not None:
        zs = [float(v) for v in z_values]
        if not zs or not all(math.isfinite(v) for v in zs):
            raise ValueError(f"z_values must be a non-empty list of finite heights [m], got {z_values!r}")
        panels = [(v, []) for v in zs]
    elif targets:
        panels = depth_slices(targets, dz)
    else:
        mip_k = int(np.unravel_index(np.argmax(np.abs(image.data)), image.data.shape)[2])
        panels = [(float(z[mip_k]), [])]
    area_t = _check_area(area) if area is not None else None
    peak = _image_peak(image)
    mask = _mask(image)
    n = len(panels)
    tall = abs(y[-1] - y[0]) >= abs(x[-1] - x[0])
    ncols = min(n, (4 if n <= 8 else 6) if tall else 3)
    nrows = math.ceil(n / ncols)
    w, h = _xy_panel_size(abs(x[-1] - x[0]) + dz, abs(y[-1] - y[0]) + dz, panel_w=2.8 if nrows <= 2 else 2.0)
    if nrows > 2:  # keep many-depth figures within ~16 in: shrink the panels
        w, h = w * min(1.0, 5.0 / h), min(h, 5.0)
    fig = Figure(figsize=(ncols * w + 2.0, nrows * (h + 0.45) + 0.5), layout="constrained")
    axs = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False, sharex=True, sharey=True)).ravel()
    cmap = _image_cmap()
    im = None
    for ax, (zv, _) in zip(axs, panels):
        k = image.slice_index(zv)
        db = _to_db(np.abs(np.asarray(image.data[:, :, k])), peak, db_range)
        if mask is not None:
            db = np.where(mask, db, np.nan)
        im = _show_map(ax, x, y, db, cmap=cmap, vmin=-db_range, vmax=0.0)
        for t in targets:
            zb, zt = _target_z_range(t)
            at_slice = zb - dz - 1e-9 <= z[k] <= zt + dz + 1e-9
            _draw_footprint(ax, t, solid=at_slice, label_it=at_slice)
        if area_t is not None:
            _draw_area(ax, area_t, label=None)
        ax.set_title(f"z = {z[k]:+.3f} m (depth {-z[k]:.3f} m)", fontsize=9)
        _set_xy_axes(ax)
    for ax in axs[n:]:
        ax.set_visible(False)
    for i, ax in enumerate(axs[:n]):
        if i % ncols:
            ax.set_ylabel("")
        if i // ncols != nrows - 1 and i + ncols < n:
            ax.set_xlabel("")
    cb = fig.colorbar(im, ax=list(axs[:n]), shrink=0.8, aspect=30)
    cb.set_label("|image| [dB re image max]")
    sup = title or "horizontal cuts at the target depths"
    fig.suptitle(sup + ("  (image is all zero)" if peak == 0 else ""), fontsize=11)
    return _save(fig, path)


def plot_horizontal_cuts_per_depth(image: Image3D, targets: Sequence[Target], out_dir: str | Path,
                                   db_range: float = 30.0, *, area: Sequence[float] | None = None,
                                   prefix: str = "cut") -> list[Path]:
    """One horizontal-cut PNG per distinct target depth (see plot_horizontal_cuts), named by depth in mm."""
    targets = list(targets)
    if not targets:
        raise ValueError("plot_horizontal_cuts_per_depth needs at least one target (use plot_horizontal_cuts)")
    _, _, z = _check_image(image)
    out_dir = Path(out_dir)
    paths = []
    for zv, group in depth_slices(targets, _grid_step(z)):
        names = ", ".join(_target_name(t) for t in group)
        p = out_dir / f"{prefix}_depth{round(-zv * 1000):04d}mm.png"
        paths.append(plot_horizontal_cuts(image, targets, p, z_values=[zv], db_range=db_range, area=area,
                                          title=f"horizontal cut at depth {-zv:.3f} m ({names})"))
    return paths


def plot_vertical_cut(image: Image3D, targets: Sequence[Target], path: str | Path, axis: str = "x",
                      at: float | None = None, db_range: float = 30.0, *, title: str | None = None) -> Path:
    """PNG of a vertical section in dB re the image max: x-z at y = at (axis 'x') or y-z at x = at (axis 'y')."""
    x, y, z = _check_image(image)
    db_range = _check_db_range(db_range)
    if axis not in ("x", "y"):
        raise ValueError(f"axis must be 'x' (across-track x-z section) or 'y' (along-track y-z), got {axis!r}")
    targets = list(targets)
    if at is None:
        if targets:
            big = max(targets, key=lambda t: math.prod(t.footprint_half_extents()))
            at = big.y if axis == "x" else big.x
        else:
            i, j, _ = np.unravel_index(np.argmax(np.abs(image.data)), image.data.shape)
            at = float(y[j] if axis == "x" else x[i])
    at = float(at)
    if not math.isfinite(at):
        raise ValueError(f"at must be a finite position [m], got {at!r}")
    peak = _image_peak(image)
    mask = _mask(image)
    if axis == "x":
        j = int(np.argmin(np.abs(y - at)))
        h_axis, mag = x, np.abs(np.asarray(image.data[:, j, :]))
        supported = None if mask is None else mask[:, j]
        at_used, h_name, cut_name = float(y[j]), "x across-track [m]", "y"
    else:
        i = int(np.argmin(np.abs(x - at)))
        h_axis, mag = y, np.abs(np.asarray(image.data[i, :, :]))
        supported = None if mask is None else mask[i, :]
        at_used, h_name, cut_name = float(x[i]), "y along-track [m]", "x"
    db = _to_db(mag, peak, db_range)
    if supported is not None:
        db = np.where(supported[:, None], db, np.nan)
    span_h = abs(h_axis[-1] - h_axis[0]) + _grid_step(h_axis)
    fig = Figure(figsize=(min(max(2.0 * span_h, 5.0), 11.0), 3.6), layout="constrained")
    ax = fig.add_subplot()
    im = _show_map(ax, h_axis, z, db, cmap=_image_cmap(), vmin=-db_range, vmax=0.0)
    ax.axhline(0.0, color="white", lw=0.8, ls=":")
    near = max(0.25, 2 * _grid_step(y if axis == "x" else x))
    for t in targets:
        hx, hy = t.footprint_half_extents()
        c_h, half_h, c_cut, half_cut = (t.x, hx, t.y, hy) if axis == "x" else (t.y, hy, t.x, hx)
        off = abs(c_cut - at_used) - half_cut
        if off > near:
            continue
        solid = off <= 1e-9
        zb, zt = _target_z_range(t)
        ax.add_patch(Rectangle((c_h - half_h, zb), 2 * half_h, max(zt - zb, 1e-3), fill=False, edgecolor="white",
                               lw=1.4 if solid else 0.9, ls="-" if solid else "--", zorder=6))
        ax.text(c_h + half_h, zt, " " + _target_name(t), color="white", fontsize=7, ha="left", va="top",
                zorder=7, path_effects=_TEXT_STROKE)
    ax.set_xlabel(h_name)
    ax.set_ylabel("z [m] (0 = surface)")
    cb = fig.colorbar(im, ax=ax)
    cb.set_label("|image| [dB re image max]")
    kind = "across-track (x-z)" if axis == "x" else "along-track (y-z)"
    ax.set_title(title or f"{kind} section at {cut_name} = {at_used:.3f} m")
    return _save(fig, path)


def plot_detections(detections: Sequence, targets: Sequence[Target], area: Sequence[float], path: str | Path,
                    image: Image3D | None = None, matched: Sequence[bool] | None = None, *,
                    db_range: float = 30.0, title: str | None = None) -> Path:
    """PNG of the CFAR detections (marker area ~ score) over the truth outlines and the max-intensity projection."""
    area_t = _check_area(area)
    db_range = _check_db_range(db_range)
    dets = list(detections)
    if matched is not None:
        matched = [bool(m) for m in matched]
        if len(matched) != len(dets):
            raise ValueError(f"matched has {len(matched)} entries but there are {len(dets)} detections")
    xy = np.array([[d.x, d.y] for d in dets], dtype=np.float64).reshape(-1, 2)
    score = np.array([d.score for d in dets], dtype=np.float64)
    if not (np.all(np.isfinite(xy)) and np.all(np.isfinite(score))):
        raise ValueError("detections have non-finite positions or scores")
    if image is not None:
        x, y, _ = _check_image(image)
        x_span, y_span = (min(x[0], x[-1]), max(x[0], x[-1])), (min(y[0], y[-1]), max(y[0], y[-1]))
    else:
        x_span, y_span = area_t[:2], area_t[2:]
    lo_x, hi_x = min(x_span[0], area_t[0]), max(x_span[1], area_t[1])
    lo_y, hi_y = min(y_span[0], area_t[2]), max(y_span[1], area_t[3])
    w, h = _xy_panel_size(hi_x - lo_x, hi_y - lo_y, panel_w=4.0)
    fig = Figure(figsize=(max(w + (1.4 if image is not None else 0.6), 4.8), h + 1.5), layout="constrained")
    ax = fig.add_subplot()
    if image is not None:
        mip = _max_projection(image)
        mask = _mask(image)
        db = _to_db(mip, float(mip[mask].max()) if mask is not None and mask.any() else float(mip.max()), db_range)
        if mask is not None:
            db = np.where(mask, db, np.nan)
        im = _show_map(ax, x, y, db, cmap=_image_cmap("gray"), vmin=-db_range, vmax=0.0, alpha=0.9)
        cb = fig.colorbar(im, ax=ax, shrink=0.8)
        cb.set_label("max-intensity projection [dB]")
    for t in targets:
        _draw_footprint(ax, t, solid=True, color="tab:cyan")
    _draw_area(ax, area_t, label=None)
    if len(dets):
        s_max = float(np.max(np.abs(score))) or 1.0
        sizes = 15.0 + 120.0 * np.abs(score) / s_max
        if matched is None:
            ax.scatter(xy[:, 0], xy[:, 1], s=sizes, facecolors="none", edgecolors="tab:orange", lw=1.5, zorder=8)
        else:
            m = np.array(matched, dtype=bool)
            ax.scatter(xy[m, 0], xy[m, 1], s=sizes[m], marker="o", facecolors="none", edgecolors="lime", lw=1.6,
                       zorder=8)
            ax.scatter(xy[~m, 0], xy[~m, 1], s=sizes[~m], marker="X", color="red", lw=0.5, zorder=8)
    handles = [Line2D([], [], color="tab:cyan", label=f"truth ({len(list(targets))})")]
    if matched is None:
        handles.append(Line2D([], [], ls="", marker="o", mfc="none", mec="tab:orange",
                              label=f"detections ({len(dets)})"))
    else:
        n_m = sum(matched)
        handles += [Line2D([], [], ls="", marker="o", mfc="none", mec="lime", label=f"matched ({n_m})"),
                    Line2D([], [], ls="", marker="X", color="red", label=f"unmatched ({len(dets) - n_m})")]
    handles.append(Line2D([], [], ls="--", color="black", label="investigation area"))
    fig.legend(handles=handles, loc="outside lower center", ncols=2, fontsize=8, frameon=False)
    pad = 0.03 * max(hi_x - lo_x, hi_y - lo_y)
    ax.set_xlim(lo_x - pad, hi_x + pad)
    ax.set_ylim(lo_y - pad, hi_y + pad)
    _set_xy_axes(ax)
    ax.set_title(title or "CFAR detections over the truth\n(marker size ~ score)", fontsize=10)
    return _save(fig, path)


def plot_image_products(image: Image3D, targets: Sequence[Target], detections: Sequence, area: Sequence[float],
                        fig_dir: str | Path, matched: Sequence[bool] | None = None) -> dict[str, Path]:
    """The image's figures of a run or a `process` call: horizontal cuts, a vertical cut, detections (PNG)."""
    fig_dir = Path(fig_dir)
    fig_dir.mkdir(parents=True, exist_ok=True)
    return {"horizontal_cuts": plot_horizontal_cuts(image, targets, fig_dir / "horizontal_cuts.png", area=area),
            "vertical_cut": plot_vertical_cut(image, targets, fig_dir / "vertical_cut.png"),
            "detections": plot_detections(detections, targets, area, fig_dir / "detections.png", image=image,
                                          matched=matched)}


# ----------------------------------------------------------------------------------------------------------------
# radar data
# ----------------------------------------------------------------------------------------------------------------

_BSCAN_MAX_COLUMNS = 2000


def _bscan_columns(samples: np.ndarray, along: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Traces averaged into a regular along-track grid (empty bins nan): (centres [B], traces [B, Ns])."""
    lo, hi = float(along.min()), float(along.max())
    d = np.diff(np.sort(along))
    d = d[d > 1e-9]
    step = float(np.median(d)) if d.size else 1.0
    step = max(step, (hi - lo) / _BSCAN_MAX_COLUMNS) if hi > lo else 1.0
    nb = max(1, int(math.floor((hi - lo) / step + 1e-9)) + 1)
    idx = np.minimum(((along - lo) / step + 0.5).astype(np.int64), nb - 1)
    sums = np.zeros((nb, samples.shape[1]), dtype=np.float64)
    np.add.at(sums, idx, samples)
    n = np.bincount(idx, minlength=nb).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        traces = sums / n[:, None]
    return lo + step * np.arange(nb), traces


def plot_bscan(samples: np.ndarray, t: np.ndarray, along: np.ndarray, path: str | Path,
               title: str = "B-scan", *, clip_percentile: float = 99.5) -> Path:
    """PNG of a B-scan: samples [M, Ns] at along-track positions along [M] (m), time t [Ns] (s) shown in ns."""
    s = np.asarray(samples)
    tt = np.asarray(t, dtype=np.float64)
    a = np.asarray(along, dtype=np.float64)
    if s.ndim != 2:
        raise ValueError(f"samples must be 2D [M, Ns], got shape {s.shape}")
    if tt.ndim != 1 or tt.size != s.shape[1]:
        raise ValueError(f"t must have shape [Ns] = [{s.shape[1]}], got {tt.shape}")
    if a.ndim != 1 or a.size != s.shape[0]:
        raise ValueError(f"along must have shape [M] = [{s.shape[0]}], got {a.shape}")
    if s.shape[0] == 0 or s.shape[1] == 0:
        raise ValueError(f"samples is empty (shape {s.shape})")
    if np.iscomplexobj(s):
        s = s.real
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(tt)) and np.all(np.isfinite(a))):
        raise ValueError("samples, t and along must be finite")
    if tt.size > 1 and not np.all(np.diff(tt) > 0):
        raise ValueError("t must be strictly increasing")
    if not 0 < clip_percentile <= 100:
        raise ValueError(f"clip_percentile must be in (0, 100], got {clip_percentile}")
    centres, traces = _bscan_columns(s.astype(np.float64), a)
    vmax = float(np.percentile(np.abs(s), clip_percentile)) or float(np.abs(s).max()) or 1.0
    fig = Figure(figsize=(7.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    import matplotlib

    cmap = matplotlib.colormaps["gray"].with_extremes(bad="tab:olive")
    t_ns = tt * 1e9
    im = _show_map(ax, centres, t_ns, traces, cmap=cmap, vmin=-vmax, vmax=vmax)
    ax.set_ylim(_cell_edges(t_ns)[-1], _cell_edges(t_ns)[0])  # time runs down
    ax.set_xlabel("y along-track [m]")
    ax.set_ylabel("time [ns]")
    cb = fig.colorbar(im, ax=ax)
    cb.set_label(f"amplitude (clipped at the {clip_percentile:g}th pct of |a|)")
    ax.set_title(f"{title}  ({s.shape[0]} A-scans)")
    return _save(fig, path)


def plot_bscans_per_sweep(samples: np.ndarray, t: np.ndarray, sweep: np.ndarray, channel: np.ndarray,
                          along: np.ndarray, out_dir: str | Path, channel_to_plot: int = 0,
                          max_sweeps: int | None = None, *, prefix: str = "bscan") -> list[Path]:
    """One B-scan PNG per sweep (sweep >= 0) of channel `channel_to_plot`; max_sweeps spreads them evenly."""
    s = np.asarray(samples)
    sw, ch, a = np.asarray(sweep), np.asarray(channel), np.asarray(along, dtype=np.float64)
    if s.ndim != 2:
        raise ValueError(f"samples must be 2D [M, Ns], got shape {s.shape}")
    for name, v in (("sweep", sw), ("channel", ch), ("along", a)):
        if v.shape != (s.shape[0],):
            raise ValueError(f"{name} must have shape [M] = [{s.shape[0]}], got {v.shape}")
    if max_sweeps is not None and (not isinstance(max_sweeps, (int, np.integer)) or max_sweeps < 1):
        raise ValueError(f"max_sweeps must be a positive integer or None, got {max_sweeps!r}")
    sel_ch = ch == channel_to_plot
    if s.shape[0] and not sel_ch.any():
        raise ValueError(f"no A-scan has channel {channel_to_plot} (channels present: {sorted(set(ch.tolist()))})")
    ids = np.unique(sw[sel_ch & (sw >= 0)])
    if max_sweeps is not None and ids.size > max_sweeps:
        ids = ids[np.unique(np.round(np.linspace(0, ids.size - 1, max_sweeps)).astype(int))]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for k in ids:
        sel = sel_ch & (sw == k)
        p = out_dir / f"{prefix}_sweep{int(k):03d}_ch{int(channel_to_plot):02d}.png"
        paths.append(plot_bscan(s[sel], t, a[sel], p, title=f"sweep {int(k)}, channel {int(channel_to_plot)}"))
    return paths


# ----------------------------------------------------------------------------------------------------------------
# scores
# ----------------------------------------------------------------------------------------------------------------

def plot_pscr_bars(report_targets: Sequence[Mapping[str, Any]], path: str | Path, *,
                   title: str = "PSCR per target and method") -> Path:
    """PNG of grouped bars of PSCR [dB] per target (report.json 'targets' entries) and method (seed 000 Fig. 18)."""
    rt = list(report_targets)
    for i, t in enumerate(rt):
        if not isinstance(t, Mapping) or "pscr_db" not in t or not isinstance(t["pscr_db"], Mapping):
            raise ValueError(f"report_targets[{i}] must be a dict with a 'pscr_db' dict")
        for k, v in t["pscr_db"].items():
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"report_targets[{i}].pscr_db.{k} must be a finite number or None, got {v!r}")
    methods = pscr_methods(rt)
    n = len(rt)
    fig = Figure(figsize=(min(max(0.55 * n * max(len(methods), 1) + 1.8, 5.0), 12.0), 3.8), layout="constrained")
    ax = fig.add_subplot()
    width = 0.8 / max(len(methods), 1)
    xs = np.arange(n)
    import matplotlib

    tab = matplotlib.colormaps["tab10"]
    vals_all = [v for t in rt for v in t["pscr_db"].values() if v is not None]
    y_na = (min(vals_all + [0.0]) if vals_all else 0.0)
    for m_i, m in enumerate(methods):
        off = (m_i - (len(methods) - 1) / 2) * width
        vals = [t["pscr_db"].get(m) for t in rt]
        have = [i for i, v in enumerate(vals) if v is not None]
        ax.bar(xs[have] + off, [vals[i] for i in have], width=width * 0.95, color=tab(m_i % 10),
               label=method_name(m), zorder=3)
        for i, v in enumerate(vals):
            if v is None:
                ax.text(xs[i] + off, y_na, "n/a", rotation=90, ha="center", va="bottom", fontsize=7, color="0.4")
    ax.axhline(0.0, color="black", lw=0.8)
    labels = [f"{t.get('id') or t.get('label', i)}" + ("" if t.get("detected", True) else "*")
              for i, t in enumerate(rt)]
    ax.set_xticks(xs, labels)
    ax.set_xlim(-0.6, max(n - 0.4, 0.6))
    ax.set_xlabel("target" + ("  (* = not detected)" if any(not t.get("detected", True) for t in rt) else ""))
    ax.set_ylabel("PSCR [dB]")
    ax.grid(axis="y", color="0.85", zorder=0)
    if methods:
        ax.legend(fontsize=8, ncols=len(methods), loc="upper right")
    ax.set_title(title if n else title + " (no targets)")
    return _save(fig, path)
