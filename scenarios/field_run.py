"""Large fields: a scenario's dataset imaged tile by tile on Dask, then detected and scored like any run.

`process_field` is the tiled counterpart of `gprsar.process_dataset.process_dataset` (same files: image.h5,
detections.json, metrics.json, summary.json; same summary keys), used by `run_scenario` when the scenario has a
[tiling] section. Tiles run on the Dask LocalCluster the campaigns start (`campaign_runner.start_local_cluster`,
one single-threaded worker process per core) or on an existing scheduler. Detection and scoring read the
stitched |image| (float32, nx x ny x nz: 164 MB for 50 m x 50 m at 5 cm x 1 cm over 40 cm), not the dataset.

`synthesize_by_sweep_blocks` is the flight side: the A-scans of a large survey synthesised and recorded a block
of sweeps at a time (one realisation of the scene: the same seed and area each call, the scenario's
realisation area as in the untiled runner (gprsar.forward.realisation_area), the nominal surface echo
as the level reference, a new noise stream per block), so the synthesis never holds the whole survey.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Callable

import numpy as np

from gprsar.chain.pipeline import ChainConfig
from gprsar.chain.tiled_chain import FieldResult, TileResult, run_tiled_chain
from gprsar.detect import DetectionConfig, detect
from gprsar.geodesy import GEO_ATTRS
from gprsar.io.dataset import read_truth
from gprsar.io.image import read_images
from gprsar.io.json_values import json_safe
from gprsar.metrics.scoring import ScoringConfig
from gprsar.process_dataset import finish_summary
from scenarios.tiling_settings import TilingSettings

log = logging.getLogger(__name__)

SWEEPS_PER_BLOCK = 8  # sweeps synthesised per call by synthesize_by_sweep_blocks


def tile_cluster_plan(workers: int, memory_limit: int | None = None):
    """ClusterPlan for the tiles: `workers` (0 = cores) workers, each memory_limit [bytes] (else 0.9 x RAM / n)."""
    import psutil

    from scenarios.campaign_runner import ClusterPlan

    n = workers or os.cpu_count() or 1
    if memory_limit is not None:
        return ClusterPlan(n, int(memory_limit), "given")
    return ClusterPlan(n, int(0.9 * psutil.virtual_memory().total // n), "0.9 x machine memory / workers")


def image_field(dataset: str | Path, image_path: str | Path, config: ChainConfig, tiling: TilingSettings, *,
                scheduler: str | None = None, memory_limit: int | None = None, attrs: dict[str, Any] | None = None,
                progress: Callable[[int, int, TileResult], None] | None = None) -> FieldResult:
    """run_tiled_chain with the tiles on Dask: a LocalCluster of tiling.workers, or the scheduler at `scheduler`."""
    from distributed import Client

    from scenarios.campaign_runner import start_local_cluster

    cluster = start_local_cluster(tile_cluster_plan(tiling.workers, memory_limit)) if scheduler is None else None
    client = Client(cluster if cluster is not None else scheduler)
    try:
        return run_tiled_chain(dataset, image_path, config, tiling.tiling_config(),
                               executor=client.get_executor(pure=False), attrs=attrs, progress=progress)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _write_json(path: Path, value: Any) -> None:
    path.write_text(json.dumps(json_safe(value), indent=1, allow_nan=False))


def process_field(dataset: str | Path, out_dir: str | Path, chain: Mapping[str, Any], tiling: TilingSettings,
                  detection: DetectionConfig = DetectionConfig(), scoring: ScoringConfig = ScoringConfig(), *,
                  scheduler: str | None = None) -> dict[str, Any]:
    """Tiled imaging on Dask, detection and scoring of one dataset into out_dir; the process_dataset summary."""
    t_start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cfg = ChainConfig(**chain)
    truth = read_truth(dataset) or {}
    attrs = {"detection_json": json.dumps(dataclasses.asdict(detection)),
             "scoring_json": json.dumps(dataclasses.asdict(scoring))}
    field = image_field(dataset, out / "image.h5", cfg, tiling, scheduler=scheduler, attrs=attrs)
    geo = _geo_attrs(dataset)
    if geo:
        import h5py

        with h5py.File(out / "image.h5", "a") as f:
            for k, v in geo.items():
                f.attrs[k] = v
    images = read_images(out / "image.h5")
    primary = next(iter(images))
    dets = detect(images[primary], detection)
    _write_json(out / "detections.json", [d.to_dict() for d in dets])
    timings: dict[str, float] = {}
    counts: dict[str, Any] = {}
    for t in field.tiles:
        for k, v in t.timings.items():
            timings[k] = timings.get(k, 0.0) + v
        for k, v in t.counts.items():
            if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
                counts[k] = counts.get(k, 0) + int(v)
    summary: dict[str, Any] = {
        "dataset": str(dataset), "out_dir": str(out), "method": cfg.method, "primary_image": primary,
        "image_shape": list(images[primary].data.shape), "h_ref": field.plan.config.h_ref, "eps_r": cfg.eps_r,
        "n_detections": len(dets), "counts": counts, "timings_s": timings,
        "notes": [f"tiled: {len(field.tiles)} tiles, halo {field.plan.halo:.2f} m"]
        + [f"tile {i}: {n}" for i, n in field.summary()["empty_tiles"].items()],
        "tiling": field.summary(), "chain_config": dataclasses.asdict(field.plan.config),
        "detection_config": dataclasses.asdict(detection), "scoring_config": dataclasses.asdict(scoring),
        "files": ["image.h5", "detections.json"],
    }
    summary = finish_summary(summary, out, images, dets, tuple(truth.get("targets") or ()), primary, scoring,
                             t_start, detection)
    log.info("%s: %d tiles, %s image %s, %d detections, %.1f s", dataset, len(field.tiles), primary,
             images[primary].data.shape, len(dets), summary["total_s"])
    return summary


def _geo_attrs(dataset: str | Path) -> dict[str, Any]:
    """The dataset's geodetic anchor attributes (GEO_ATTRS), for image.h5."""
    import h5py

    with h5py.File(dataset, "r") as f:
        return {k: f.attrs[k] for k in GEO_ATTRS if k in f.attrs}


def sweep_blocks(sweep: np.ndarray, per_block: int = SWEEPS_PER_BLOCK) -> list[np.ndarray]:
    """Row ranges of consecutive blocks of `per_block` sweeps, in row (time) order; rows off a sweep (id < 0)
    go with the block before them."""
    if per_block < 1:
        raise ValueError(f"per_block must be >= 1, got {per_block}")
    sweep = np.asarray(sweep)
    ids = np.unique(sweep[sweep >= 0])
    if ids.size == 0:
        return [np.arange(sweep.size)]
    block = np.where(sweep >= 0, np.searchsorted(ids, sweep) // per_block, -1)
    known = np.flatnonzero(block >= 0)
    block = block[known[np.maximum(np.searchsorted(known, np.arange(sweep.size), side="right") - 1, 0)]]
    block = np.maximum.accumulate(block)  # a block never goes back in time
    edges = np.flatnonzero(np.diff(block)) + 1
    return np.split(np.arange(sweep.size), edges)


def synthesized_blocks(s, geometry, tl, *, per_block: int = SWEEPS_PER_BLOCK):
    """Yield (rows, SynthesisResult) of the timeline `tl` a block of sweeps at a time (module doc)."""
    from gprsar.forward.realisation_area import realisation_area
    from gprsar.forward.synthesize import synthesize
    from gprsar.forward.noise_floor import nadir_surface_echo

    ref = nadir_surface_echo(s.scene.layers[0].eps_r, s.flight.height_agl)
    for k, rows in enumerate(sweep_blocks(tl.sweep, per_block)):
        yield rows, synthesize(s.scene, s.radar, geometry, tl.tx_pos_true[rows], tl.rx_pos_true[rows],
                               tl.channel[rows], tl.q_body_to_enu[rows], seed=s.seed,
                               area=realisation_area(s.area.bounds),
                               surface_ref=ref, noise_stream=k + 1)
