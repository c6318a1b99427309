"""Speed benchmarks of the chain on the seed 000 IED grid (Sec. 4.2: 4.5 m x 12 m at dxy, ChainConfig's slices).

interp_ied, psm_ied and psm_coreg_ied run `gprsar.chain.pipeline.run_chain` itself on the synthetic IED data
(scenarios.benchmarks.ied_data) with the ChainConfig defaults (joint interpolation, interp_max_gap, subsampling,
SVD filter, traced memory, ...), and report the seconds run_chain's own stage timer measured for its
"interpolation", "psm" and "coregistration" stages; the preprocessing stages (1-6) are in params. One small
warm-up run_chain first (numba compilation or cache load, imports). live_update_ied times
`LiveImager.add_sweep`. Each bench returns {"name", "seconds", "peak_mb", "params", "note"};
`python -m scenarios.benchmarks.chain` runs all four and prints one JSON line each.
"""

from __future__ import annotations

import dataclasses
import json
import os
from typing import Any

import numpy as np

from gprsar.chain.live import LiveImager
from gprsar.chain.pipeline import ChainConfig, ChainResult, image_grid, run_chain
from gprsar.io.records import ScanRecords
from gprsar.stage_timing import StageTiming, peak_rss_mb
from scenarios.benchmarks.ied_data import IedData, build_ied, ied_chain_config, ied_records

CHAIN_STAGES = ("interpolation", "psm", "coregistration")  # the imaging stages of run_chain's PSM path


def _chain(d: IedData, coreg: bool) -> tuple[ChainResult, ChainConfig, ScanRecords]:
    """run_chain on the IED records (production defaults, `coreg`), after a small warm-up run."""
    rec = ied_records(d)
    cfg = ied_chain_config(d, coreg=coreg)
    x0, _, y0, y1 = cfg.area
    run_chain(rec.select(rec.sweep < 4), dataclasses.replace(cfg, area=(x0, x0 + 0.2, y0, y1)))  # warm-up
    return run_chain(rec, cfg), cfg, rec


def _record(name: str, seconds: float, res: ChainResult, cfg: ChainConfig, rec: ScanRecords, note: str,
            **extra: Any) -> dict[str, Any]:
    gx, gy = image_grid(rec, cfg)
    params = {"n_traces": int(rec.n_scans), "n_processed": int(res.counts["n_processed"]),
              "n_samples": int(rec.samples.shape[1]), "grid": [int(gx.size), int(gy.size)],
              "nz": int(cfg.z_axis().size), "coreg": cfg.coreg, "interp_channels": cfg.interp_channels,
              "interp_max_gap": cfg.interp_max_gap, "subsample_spacing": res.counts.get("subsample_spacing"),
              "trace_memory": cfg.trace_memory, "stages_s": dict(res.timings),
              "traced_peak_mb": dict(res.peak_mb), "loadavg": os.getloadavg()[0], **extra}
    return {"name": name, "seconds": seconds, "peak_mb": peak_rss_mb(), "params": params, "note": note}


def bench_interp_ied(d: IedData | None = None, with_3d_ratio: bool = True) -> dict[str, Any]:
    """run_chain's "interpolation" stage [s]: grid_groups on all traces (per direction, channels joint)."""
    d = d or build_ied()
    res, cfg, rec = _chain(d, coreg=True)
    sec = res.timings["interpolation"]
    groups = sorted(k for k in res.counts if k.startswith("masked_cells_g"))
    note = ("grid_groups: bounded by Qhull (the 2D Delaunay) and the sparse W @ X products per channel; the "
            "triangle rasterisation is NumPy")
    extra: dict[str, Any] = {"groups": len(groups)}
    if with_3d_ratio:
        r = interp_3d_ratio(d, sec, int(res.counts["n_processed"]), cfg)
        extra.update(r)
        note += f"; full-3D scipy LinearNDInterpolator extrapolated {r['ratio_3d_vs_2d']:.0f}x slower"
    return _record("interp_ied", sec, res, cfg, rec, note, **extra)


def interp_3d_ratio(d: IedData, t2d: float, n_scans: int, cfg: ChainConfig, window: tuple[float, float] = (0.4, 0.8),
                    n_sub_t: int = 20) -> dict[str, Any]:
    """Seed 000 Table 1: full-3D scipy LinearNDInterpolator vs the chain's 2D interpolation (t2d [s], n_scans).

    The 3D interpolation (x, y, t as coordinates) runs on the scans of both channels inside a window of the
    area and on n_sub_t time samples, onto the grid points of that window; its time is extrapolated linearly in
    the number of points (input and query grow together) to n_scans scans of all samples, which underestimates
    the N log N growth of the 3D triangulation. t2d is run_chain's interpolation stage on those n_scans.
    """
    from scipy.interpolate import LinearNDInterpolator

    x0, y0 = 1.0, 4.0
    inwin = np.nonzero((d.cmp_xy[:, 0] >= x0) & (d.cmp_xy[:, 0] <= x0 + window[0])
                       & (d.cmp_xy[:, 1] >= y0) & (d.cmp_xy[:, 1] <= y0 + window[1]))[0]
    xy = d.cmp_xy[inwin]
    n_sub = inwin.size
    tz = np.arange(n_sub_t) * d.dt * 1e9  # ns, so that the axes have similar scales
    pts = np.column_stack([np.repeat(xy, n_sub_t, axis=0), np.tile(tz, n_sub)])
    vals = d.traces[inwin, :n_sub_t].ravel()
    gx = cfg.dxy * np.arange(np.ceil(x0 / cfg.dxy - 1e-9), np.floor((x0 + window[0]) / cfg.dxy + 1e-9) + 1)
    gy = cfg.dxy * np.arange(np.ceil(y0 / cfg.dxy - 1e-9), np.floor((y0 + window[1]) / cfg.dxy + 1e-9) + 1)
    q = np.stack(np.meshgrid(gx, gy, tz, indexing="ij"), axis=-1).reshape(-1, 3)
    timing = StageTiming()
    with timing.stage("3d"):
        LinearNDInterpolator(pts, vals)(q)
    t3d = timing.seconds["3d"]
    scale = (n_scans * d.traces.shape[1]) / (n_sub * n_sub_t)
    return {"t3d_subset_s": t3d, "subset_scans": int(n_sub), "subset_samples": n_sub_t,
            "t3d_extrapolated_s": t3d * scale, "t2d_full_s": t2d, "ratio_3d_vs_2d": t3d * scale / t2d}


def bench_psm_ied(d: IedData | None = None) -> dict[str, Any]:
    """run_chain's "psm" stage [s] without co-registration: one migration of the combined grid."""
    d = d or build_ied()
    res, cfg, rec = _chain(d, coreg=False)
    return _record("psm_ied", res.timings["psm"], res, cfg, rec,
                   "channel combination + migrate (PSM): bounded by the per-(kx, ky, f) phase accumulation over "
                   "the slices (numba, parallel) and the 3D FFTs (scipy.fft workers=-1)", migrations=1,
                   pad_cells=int(np.ceil(cfg.psm_pad / cfg.dxy)))


def bench_psm_coreg_ied(d: IedData | None = None) -> dict[str, Any]:
    """run_chain's "psm" + "coregistration" stages [s]: forward and backward migrated, registered, summed."""
    d = d or build_ied()
    res, cfg, rec = _chain(d, coreg=True)
    sec = res.timings["psm"] + res.timings["coregistration"]
    return _record("psm_coreg_ied", sec, res, cfg, rec,
                   "two migrations (FFT + numba phase accumulation) plus combine_groups (zero-padded 3D FFT "
                   "correlations for the registration)", migrations=2,
                   shift_voxels=res.coreg_shift.get("psm", []), pad_cells=int(np.ceil(cfg.psm_pad / cfg.dxy)))


def bench_live_update_ied(d: IedData | None = None, n_before: int = 60) -> dict[str, Any]:
    """Live imaging: `LiveImager.add_sweep` [s] for one new 12 m sweep after n_before sweeps (2 channels)."""
    d = d or build_ied()
    rec = ied_records(d)
    cfg = ied_chain_config(d, average_scope="sweep")  # live imaging needs per-sweep averages
    live = LiveImager(cfg, cfg.area)
    live.add_sweep(rec.select(rec.sweep < n_before))  # the state after n_before sweeps (one call)
    new = rec.select(rec.sweep == n_before)
    timing = StageTiming()  # LiveImager does not trace memory
    with timing.stage("add_sweep"):
        live.add_sweep(new)
    return {"name": "live_update_ied", "seconds": timing.seconds["add_sweep"], "peak_mb": peak_rss_mb(),
            "params": {"sweeps_before": n_before, "scans_in_sweep": int(new.n_scans),
                       "grid": [int(live.gx.size), int(live.gy.size)], "nz": int(live.z.size),
                       "loadavg": os.getloadavg()[0]},
            "note": "one sweep: preprocessing of its scans, re-triangulation of its direction (Qhull), changed "
                    "rows of the sparse product, one PSM of that direction and the co-registration; bounded by "
                    "the PSM and the triangulation"}


def run_all() -> list[dict[str, Any]]:
    """All chain benchmarks on one synthetic IED data set."""
    d = build_ied()
    return [bench_interp_ied(d), bench_psm_ied(d), bench_psm_coreg_ied(d), bench_live_update_ied(d)]


if __name__ == "__main__":
    for r in run_all():
        print(json.dumps(r))
