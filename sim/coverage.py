"""Coverage analysis of a survey: samples per cell, coverage %, contributing sweeps (seed 001 Sec. IV, VI).

Measurement positions are the common mid-points (CMP) of the channels the radar records: for a plan, each
trigger along a sweep records the channels of one step of the array's switching sequence (two channels per
step for the array-3x4), so every trigger gives two samples at two CMPs; for a flown dataset, the CMP of each
A-scan is (tx_pos + rx_pos) / 2.

Cells: sized by the sampling criterion of seed 001 eq. 3, Delta_u = lambda_min sqrt(L^2/4 + h^2) / (2 L)
(0.45 lambda_min along-track for the 2 m mask length, 0.79 lambda_min across-track for 1 m, at h = 1.5 m),
or lambda_min / 2 (`cell="nyquist"`). The grid is the image grid of the area: n = round(extent / Delta) + 1
nodes from edge to edge (pitch extent / (n - 1), within half a cell of Delta) and one cell centred on each
node, so the outer cells overhang the area by half a pitch. This reading reproduces seed 001 Table I: its
0.8 m x 0.8 m domain then has 11 x 19 = 209 cells, and 209 is the only cell count below 600 for which both
54.55 % and 73.21 % are whole numbers of cells. Every sweep of the scheme's lattice that puts samples in the
grid contributes to the counts; "sweeps" counts those with samples inside the area itself (the paper's
"sweeps that provide measurements within the domain"). Positions are rounded to 1 nm before binning, so
CMP paths lying exactly on a cell edge always fall in the same cell.

Theoretical positions (`measurement_positions`): triggers every `step` metres along each sweep (default
speed x step duration, 2.33 cm for the array-3x4 at 0.5 m/s; seed 001 Table I assumes 2 cm), the switching
sequence phased so that its first step is recorded where the sweep enters the area.

Agreement with seed 001 Table I (0.8 m x 0.8 m, 2 cm step, heading "nose-forward"; ours / paper, mean, std,
coverage, sweeps):
U-40 0.82/0.83, 0.93/0.88, 51.7/54.6 %, 3/3; U-20 1.78/1.78, 0.97/0.83, 97.1/100 %, 7/7; 3X-80 1.31/1.31,
0.93/0.95, 75.6/73.2 %, 3/3; 3X-40 2.75/2.75, 1.23/1.01, 97.1/100 %, 9/9. The means and sweep counts are
robust; std and coverage depend on where the switching sequence's steps fall along-track relative to the cells
(which the paper does not state): over all phasings std varies by up to ~30 % and coverage by up to ~10
points (3X-80 most), so tests hold means to 5 %, coverage to 5 points and std to 25 %. With the default heading
"fixed" (sim.plan.heading) means and sweeps are the same and std / coverage move within that spread (U-40
0.90 / 52.2 %, 3X-80 0.97 / 75.1 %, 3X-40 1.24 / 97.6 %, U-20 unchanged).

CLI (scenarios/coverage.py, which also draws the map): python -m scenarios.coverage --scheme U-40 --area 0.8x0.8
--step 0.02 --json, or --dataset runs/x/dataset.h5 [--area ...] --json [--png map.png]
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gprsar.radar.array_presets import ArrayGeometry
from gprsar.radar.sampling_criterion import sampling_interval
from sim.plan.heading import DEFAULT_HEADING, Heading, check_heading
from sim.plan.survey_plan import SurveyPlan
from sim.plan.sweep_patterns import F_MAX_DEFAULT, cmp_offsets_across, lambda_min, plan_survey

MASK_ALONG = 2.0  # masked-SAR mask length along-track, seed 001 Sec. II-B [m]
MASK_ACROSS = 1.0  # mask width across-track [m]


def cell_sizes(cell: str = "criterion", *, f_max: float = F_MAX_DEFAULT, height: float = 1.5,
               mask_along: float = MASK_ALONG, mask_across: float = MASK_ACROSS) -> tuple[float, float]:
    """(cell_along, cell_across) [m]: eq. 3 ('criterion') or lambda_min/2 ('nyquist')."""
    if cell == "criterion":
        return (sampling_interval(f_max=f_max, aperture=mask_along, height=height),
                sampling_interval(f_max=f_max, aperture=mask_across, height=height))
    lam = lambda_min(f_max)
    if cell == "nyquist":
        return lam / 2.0, lam / 2.0
    raise ValueError(f"cell must be 'criterion' or 'nyquist', got {cell!r}")


def _axis_edges(lo: float, hi: float, size: float) -> np.ndarray:
    n_int = max(int(round((hi - lo) / size)), 1)
    pitch = (hi - lo) / n_int
    nodes = lo + pitch * np.arange(n_int + 1)
    return np.concatenate([nodes - pitch / 2, [nodes[-1] + pitch / 2]])


def cell_edges(area: tuple[float, float, float, float], cell_along: float,
               cell_across: float) -> tuple[np.ndarray, np.ndarray]:
    """Cell edges across (x) and along (y) [m] of the node-centred grid over `area` (see module doc)."""
    x_min, x_max, y_min, y_max = _check_area(area)
    if not (cell_along > 0 and cell_across > 0):
        raise ValueError(f"cell sizes must be > 0 m, got along {cell_along}, across {cell_across}")
    return _axis_edges(x_min, x_max, cell_across), _axis_edges(y_min, y_max, cell_along)


def _check_area(area) -> tuple[float, float, float, float]:
    try:
        x_min, x_max, y_min, y_max = (float(v) for v in area)
    except (TypeError, ValueError):
        raise ValueError(f"area must be (x_min, x_max, y_min, y_max) in metres, got {area!r}") from None
    if not (x_max > x_min and y_max > y_min):
        raise ValueError(f"area must have x_max > x_min and y_max > y_min, got {area!r}")
    return x_min, x_max, y_min, y_max


def _check_positions(positions_xy: np.ndarray) -> np.ndarray:
    p = np.asarray(positions_xy, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"positions_xy must have shape [M, 2] (x, y), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("positions_xy has non-finite values")
    return np.round(p, 9)


def samples_per_cell_map(positions_xy: np.ndarray, area: tuple[float, float, float, float], cell_along: float,
                         cell_across: float) -> np.ndarray:
    """Samples per cell [n_across, n_along] (int) of the node-centred grid over `area`."""
    p = _check_positions(positions_xy)
    ex, ey = cell_edges(area, cell_along, cell_across)
    counts, _, _ = np.histogram2d(p[:, 0], p[:, 1], bins=[ex, ey])
    return counts.astype(np.int64)


def coverage_stats(positions_xy: np.ndarray, area: tuple[float, float, float, float], cell_along: float,
                   cell_across: float, sweep_ids: np.ndarray | None = None) -> dict:
    """Mean / std of samples per cell, coverage % (cells with >= 1 sample) and contributing sweeps."""
    counts = samples_per_cell_map(positions_xy, area, cell_along, cell_across)
    ex, ey = cell_edges(area, cell_along, cell_across)
    out = {
        "samples_per_cell_mean": float(counts.mean()),
        "samples_per_cell_std": float(counts.std()),
        "coverage_pct": float(100.0 * np.count_nonzero(counts) / counts.size),
        "samples_per_cell_max": int(counts.max()),
        "n_cells": int(counts.size),
        "grid_shape": [int(counts.shape[0]), int(counts.shape[1])],
        "n_samples_in_grid": int(counts.sum()),
        "cell_along": float(cell_along),
        "cell_across": float(cell_across),
        "pitch_along": float(ey[1] - ey[0]),  # actual cell size of the node-centred grid [m]
        "pitch_across": float(ex[1] - ex[0]),
        "sweeps": None,
    }
    if sweep_ids is not None:
        p = _check_positions(positions_xy)
        ids = np.asarray(sweep_ids)
        if ids.shape != (p.shape[0],):
            raise ValueError(f"sweep_ids must have shape [{p.shape[0]}], got {ids.shape}")
        x_min, x_max, y_min, y_max = _check_area(area)
        inside = (p[:, 0] >= x_min) & (p[:, 0] <= x_max) & (p[:, 1] >= y_min) & (p[:, 1] <= y_max)
        valid = inside & (ids >= 0)
        out["sweeps"] = int(np.unique(ids[valid]).size)
    return out


def measurement_positions(plan: SurveyPlan, geometry: ArrayGeometry, *, step: float | None = None,
                          heading: Heading = DEFAULT_HEADING) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Theoretical CMP positions [M, 2] m, sweep index [M] and channel row [M] of every sample of `plan`.

    step: along-track trigger spacing [m] (None: plan.speed x geometry.step_duration). heading (sim.plan.heading):
    'fixed' (constant yaw, body y always to -x) or 'nose-forward' (CMP order flips on backward sweeps).
    """
    if step is None:
        step = plan.speed * geometry.step_duration
    if not np.isfinite(step) or step <= 0:
        raise ValueError(f"step must be > 0 m, got {step}")
    check_heading(heading)
    _, _, y_min, y_max = _check_area(plan.area)
    n_steps = len(geometry.steps)
    steps = [np.asarray(s, dtype=np.int64) for s in geometry.steps]
    xy, sw, ch = [], [], []
    for s in plan.sweeps:
        d = s.direction
        offs = cmp_offsets_across(geometry, d if heading == "nose-forward" else 1)
        entry = y_min if d > 0 else y_max
        # triggers at entry + d k step, k integer, within [y_start, y_end]; sequence step = k mod n_steps
        k0 = math.ceil((d * (s.y_start - entry)) / step - 1e-9)
        k1 = math.floor((d * (s.y_end - entry)) / step + 1e-9)
        if k1 < k0:
            continue
        k = np.arange(k0, k1 + 1)
        y = entry + d * k * step
        for j in range(n_steps):
            sel = np.mod(k, n_steps) == j
            if not np.any(sel):
                continue
            for c in steps[j]:
                xy.append(np.column_stack([np.full(sel.sum(), s.x + offs[c]), y[sel]]))
                sw.append(np.full(sel.sum(), s.index))
                ch.append(np.full(sel.sum(), c))
    if not xy:
        raise ValueError("plan gives no trigger positions (sweeps shorter than one step?)")
    return np.concatenate(xy), np.concatenate(sw), np.concatenate(ch)


def plan_coverage(plan: SurveyPlan, geometry: ArrayGeometry, *, step: float | None = None, cell: str = "criterion",
                  f_max: float = F_MAX_DEFAULT, heading: Heading = DEFAULT_HEADING,
                  area: tuple[float, float, float, float] | None = None) -> dict:
    """coverage_stats of the theoretical measurement positions of `plan` over its area (or `area`)."""
    pos, sw, _ = measurement_positions(plan, geometry, step=step, heading=heading)
    along, across = cell_sizes(cell, f_max=f_max, height=plan.height_agl)
    out = coverage_stats(pos, area or plan.area, along, across, sweep_ids=sw)
    out["scheme"] = plan.scheme
    return out


def theoretical_plan(scheme: str, area: tuple[float, float, float, float], geometry: ArrayGeometry, *,
                     height: float = 1.5, speed: float = 0.5, cell: str = "criterion",
                     f_max: float = F_MAX_DEFAULT, margin_along: float = 1.0) -> SurveyPlan:
    """Plan whose sweeps reach every cell of the node-centred grid over `area` (margin = half a cell pitch)."""
    along, across = cell_sizes(cell, f_max=f_max, height=height)
    ex, ey = cell_edges(area, along, across)
    margin_across = float(area[0] - ex[0])
    return plan_survey(area, scheme, geometry, height, speed, margin_along=max(margin_along, area[2] - ey[0]),
                       margin_across=margin_across, f_max=f_max)


def dataset_positions(path: str | Path, *, include_off_sweep: bool = False):
    """(CMP positions [M, 2] m, sweep index [M] or None, area or None) of a flown dataset.h5.

    Reads the complete rows' positions, flags and sweep through the dataset reader
    (`gprsar.io.dataset.read_scan_positions`, the format's one owner), not the A-scans, so large datasets are
    cheap to analyse; scans flagged OFF_SWEEP are dropped unless include_off_sweep.
    """
    from gprsar.io.dataset import read_scan_positions
    from gprsar.io.flags import OFF_SWEEP

    p = Path(path)
    if not p.exists():
        raise ValueError(f"dataset {p} does not exist")
    geo = read_scan_positions(p)
    cmp_xy = 0.5 * (geo.tx_pos[:, :2] + geo.rx_pos[:, :2])
    keep = np.all(np.isfinite(cmp_xy), axis=1)
    if not include_off_sweep:
        keep &= (geo.flags & OFF_SWEEP) == 0
    area = geo.attrs.get("area")
    if area is not None:
        area = tuple(float(v) for v in np.asarray(area).ravel())
        if len(area) != 4:
            raise ValueError(f"{p}: root attribute area must be [x_min, x_max, y_min, y_max], got {area}")
    sw = None if geo.sweep is None else geo.sweep[keep]
    return cmp_xy[keep], sw, area
