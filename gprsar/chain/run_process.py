"""`process`: dataset.h5 -> image.h5, detections.json, PNG cuts and (with ground truth) metrics.json.

Every physical parameter comes from the dataset (band f_min/f_max, dt, t0, positions, channel table); the soil
permittivity from the call, else from the dataset's /truth scene (top layer), else it is an error. Outputs in
OUT/: image.h5 (x, y, z axes [m] local ENU; magnitude [nx, ny, nz] float32 of the primary image (PSM when
computed, else masked SAR); with method "both" also images/<method>/magnitude; attrs: the chain config),
detections.json (CA-CFAR hits clustered: x, y, z [m], score, extents), cut_horizontal.png (slice of the
strongest voxel), cut_vertical_xz.png / cut_vertical_yz.png, metrics.json when targets are known (PSCR per
target, matches, Pd, false alarms per m^2, localisation errors), summary.json.

CLI: python -m gprsar.chain.run_process --dataset x.h5 --out dir [--method psm|masked-sar|both] [--coreg]
[--dxy 0.05] [--eps-r 4] [--truth lane.toml] [--set KEY=VALUE ...]; user errors exit 2 with one line.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from gprsar.image import Image3D
from gprsar.chain.pipeline import ChainConfig, run_chain
from gprsar.io.records import ScanRecords
from gprsar.scene import Scene, Target


def soil_eps_r(records: ScanRecords, eps_r: float | None) -> float:
    """Soil permittivity: the argument, else the /truth scene's top layer, else ValueError."""
    if eps_r is not None:
        if not (math.isfinite(eps_r) and eps_r >= 1.0):
            raise ValueError(f"eps_r must be a finite number >= 1, got {eps_r}")
        return float(eps_r)
    scene = (records.truth or {}).get("scene")
    if isinstance(scene, Scene):
        return float(scene.eps_r_top)
    if isinstance(scene, dict):
        layers = scene.get("layers") or []
        if layers and isinstance(layers[0], dict) and "eps_r" in layers[0]:
            return float(layers[0]["eps_r"])
    raise ValueError("eps_r not in dataset: pass EPS_R= (or --eps-r)")


def check_records(records: ScanRecords) -> None:
    """Refuse datasets the chain cannot process, with a message naming what is missing."""
    if records.n_scans == 0:
        raise ValueError("dataset holds no scans")
    if not (records.dt > 0 and math.isfinite(records.dt)):
        raise ValueError(f"dataset sample interval dt is not valid: {records.dt}")
    if not (0 <= records.f_min < records.f_max and math.isfinite(records.f_max)):
        raise ValueError(f"dataset band f_min/f_max is not valid: {records.f_min}, {records.f_max}")
    if not math.isfinite(records.t0):
        raise ValueError("dataset t0 is not finite")
    for name in ("tx_pos", "rx_pos"):
        if not np.all(np.isfinite(getattr(records, name))):
            raise ValueError(f"dataset {name} has non-finite positions")


def _targets(records: ScanRecords, truth_path: str | Path | None) -> tuple[Target, ...] | None:
    if truth_path is not None:
        try:
            from gprsar.config.scene_schema import load_targets_file
        except ImportError as exc:  # pragma: no cover - depends on the config module
            raise ValueError(f"cannot read {truth_path}: {exc}") from None
        return tuple(load_targets_file(truth_path))
    t = (records.truth or {}).get("targets")
    return tuple(t) if t else None


def _config_attrs(cfg: ChainConfig) -> dict[str, Any]:
    out = {}
    for k, v in dataclasses.asdict(cfg).items():
        if v is None:
            out[k] = "none"
        elif isinstance(v, (tuple, list)):
            out[k] = np.asarray(v, dtype=float)
        else:
            out[k] = v
    return out


def write_image(path: Path, images: dict[str, Image3D], primary: str, cfg: ChainConfig, extra: dict) -> None:
    """image.h5: x, y, z [m], magnitude [nx, ny, nz] float32 of the primary image (+ per method)."""
    import h5py

    img = images[primary]
    with h5py.File(path, "w") as f:
        f["x"], f["y"], f["z"] = img.x.astype(np.float64), img.y.astype(np.float64), img.z.astype(np.float64)
        f.create_dataset("magnitude", data=img.magnitude, compression="gzip", compression_opts=1)
        if img.mask is not None:
            f["support"] = img.mask.astype(np.uint8)
        if len(images) > 1:
            for name, im in images.items():
                f.create_dataset(f"images/{name}/magnitude", data=im.magnitude, compression="gzip",
                                 compression_opts=1)
        for k, v in _config_attrs(cfg).items():
            f.attrs[k] = v
        f.attrs["primary_method"] = primary
        f.attrs["config_json"] = json.dumps(dataclasses.asdict(cfg))
        for k, v in extra.items():
            f.attrs[k] = v


def write_cuts(out: Path, img: Image3D, title: str) -> list[str]:
    """PNG horizontal cut at the strongest voxel's slice and vertical x-z / y-z cuts through it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mag = img.magnitude
    peak = max(float(mag.max()), 1e-30)
    db = 20 * np.log10(np.maximum(mag / peak, 1e-3))
    i, j, k = np.unravel_index(int(np.argmax(mag)), mag.shape)
    files = []
    cuts = [("cut_horizontal.png", db[:, :, k].T, (img.x, img.y), ("x [m]", "y [m]"), f"z = {img.z[k]:.2f} m"),
            ("cut_vertical_xz.png", db[:, j, :].T, (img.x, img.z), ("x [m]", "z [m]"), f"y = {img.y[j]:.2f} m"),
            ("cut_vertical_yz.png", db[i, :, :].T, (img.y, img.z), ("y [m]", "z [m]"), f"x = {img.x[i]:.2f} m")]
    for name, arr, (ax0, ax1), (l0, l1), where in cuts:
        fig, ax = plt.subplots(figsize=(6, 5))
        m = ax.imshow(arr, origin="lower", aspect="auto", cmap="jet", vmin=-30, vmax=0,
                      extent=(ax0[0], ax0[-1], ax1[0], ax1[-1]))
        ax.set_xlabel(l0)
        ax.set_ylabel(l1)
        ax.set_title(f"{title}, {where}")
        fig.colorbar(m, ax=ax, label="normalised amplitude [dB]")
        fig.tight_layout()
        fig.savefig(out / name, dpi=90)
        plt.close(fig)
        files.append(name)
    return files


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return None if not math.isfinite(float(v)) else float(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    return v


def process_dataset(dataset_path: str | Path, out_dir: str | Path, *, method: str = "psm", coreg: bool = False,
                    dxy: float = 0.05, eps_r: float | None = None, truth_path: str | Path | None = None,
                    cfar_pfa: float = 1e-4, cfar_guard: int = 2, cfar_train: int = 8, cfar_min_voxels: int = 4,
                    match_tolerance: float = 0.1, clutter_region: float = 1.0, **overrides: Any) -> dict:
    """Read the dataset, run the chain, write the outputs to out_dir; returns a summary dict (JSON-ready)."""
    t_start = time.perf_counter()
    try:
        from gprsar.io.dataset import read_dataset
    except ImportError as exc:  # pragma: no cover - depends on the dataset module
        raise ValueError(f"dataset reader unavailable: {exc}") from None
    path = Path(dataset_path)
    if not path.is_file():
        raise ValueError(f"dataset not found: {path}")
    fields = {f.name for f in dataclasses.fields(ChainConfig)}
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise ValueError(f"unknown chain option(s) {unknown}; known: {sorted(fields)}")
    records = read_dataset(path)
    check_records(records)
    cfg = ChainConfig(method=method, coreg=coreg, dxy=dxy, eps_r=soil_eps_r(records, eps_r), **overrides)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    res = run_chain(records, cfg)
    primary = "psm" if "psm" in res.images else "masked-sar"
    img = res.images[primary]
    write_image(out / "image.h5", res.images, primary, cfg, {"h_ref": res.h_ref, "dataset": str(path)})
    from gprsar.detect.cfar import cfar_detect
    from gprsar.detect.clustering import cluster_detections

    hits = cfar_detect(img, cfar_pfa, cfar_guard, cfar_train)
    dets = cluster_detections(hits, img, min_voxels=cfar_min_voxels)
    (out / "detections.json").write_text(json.dumps([_jsonable(d.to_dict()) for d in dets], indent=1))
    pngs = write_cuts(out, img, primary.upper())
    summary: dict[str, Any] = {
        "dataset": str(path), "out_dir": str(out), "method": method, "primary_image": primary,
        "image_shape": list(img.data.shape), "h_ref": res.h_ref, "eps_r": cfg.eps_r,
        "n_detections": len(dets), "counts": res.counts, "timings_s": res.timings, "notes": res.notes,
        "coreg_shift_voxels": res.coreg_shift, "files": ["image.h5", "detections.json", *pngs],
    }
    targets = _targets(records, truth_path)
    if targets:
        summary["metrics"] = score(res.images, dets, targets, primary, match_tolerance, clutter_region)
        (out / "metrics.json").write_text(json.dumps(_jsonable(summary["metrics"]), indent=1))
        summary["files"].append("metrics.json")
    summary["total_s"] = time.perf_counter() - t_start
    summary = _jsonable(summary)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def target_key(t: Target) -> str:
    """The key a target's metrics are stored under: its id, else its label."""
    return t.id or t.label


def score(images: dict[str, Image3D], dets: list, targets: Sequence[Target], primary: str, tolerance: float,
          clutter_region: float = 1.0) -> dict:
    """PSCR [dB] per target (keyed by id) and image, and the detection matching of the primary image.

    A target whose clutter region holds no supported pixel (outside the image, or in a masked hole) gets PSCR
    None and a note, so one badly covered target never hides the others' scores.
    """
    from gprsar.metrics.matching import match_detections
    from gprsar.metrics.pscr import pscr_db

    img = images[primary]
    area = (float(img.x[0]), float(img.x[-1]), float(img.y[0]), float(img.y[-1]))
    m = match_detections(dets, targets, tolerance, area)
    notes: list[str] = []
    pscr: dict[str, dict[str, float | None]] = {}
    for name, im in images.items():
        pscr[name] = {}
        for t in targets:
            try:
                pscr[name][target_key(t)] = pscr_db(im, t, clutter_region)
            except ValueError as exc:
                pscr[name][target_key(t)] = None
                notes.append(f"{name} PSCR of {target_key(t)}: {exc}")
    md = m.to_dict()
    md["ids"] = [target_key(t) for t in targets]
    return {"pscr_db": pscr, "match": md, "pd": md["pd"], "false_alarms_per_m2": md["false_alarms_per_m2"],
            "localisation_error_m": dict(zip(md["ids"], md["position_error_m"])), "tolerance_m": tolerance,
            "clutter_region_m": clutter_region, "notes": notes}


def _parse_value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry; returns the exit status (2 on user errors, with a one-line message on stderr)."""
    p = argparse.ArgumentParser(prog="python -m gprsar.chain.run_process", description=__doc__.split("\n")[0])
    p.add_argument("--dataset", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--method", default="psm", choices=["psm", "masked-sar", "both"])
    p.add_argument("--coreg", action="store_true", help="co-register forward and backward sweeps")
    p.add_argument("--dxy", type=float, default=0.05)
    p.add_argument("--eps-r", type=float, default=None)
    p.add_argument("--truth", default=None, help="lane TOML with [[targets]]")
    p.add_argument("--pfa", type=float, default=1e-4, help="CFAR design probability of false alarm per cell")
    p.add_argument("--min-voxels", type=int, default=4, help="smallest cluster of CFAR hits kept as a detection")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="ChainConfig override")
    args = p.parse_args(argv)
    try:
        overrides = {}
        for item in args.set:
            if "=" not in item:
                raise ValueError(f"--set expects KEY=VALUE, got {item!r}")
            k, v = item.split("=", 1)
            val = _parse_value(v)
            overrides[k.strip()] = tuple(val) if isinstance(val, list) else val
        summary = process_dataset(args.dataset, args.out, method=args.method, coreg=args.coreg, dxy=args.dxy,
                                  eps_r=args.eps_r, truth_path=args.truth, cfar_pfa=args.pfa,
                                  cfar_min_voxels=args.min_voxels, **overrides)
    except (ValueError, OSError, TypeError) as exc:
        msg = str(exc).strip().splitlines()
        print(f"error: {msg[0] if msg else type(exc).__name__}", file=sys.stderr)
        return 2
    m = summary.get("metrics")
    extra = f", Pd {m['pd']:.2f}, FA/m2 {m['false_alarms_per_m2']:.2f}" if m else ""
    print(f"{summary['primary_image']} image {summary['image_shape']} -> {summary['out_dir']} "
          f"({summary['n_detections']} detections{extra}, {summary['total_s']:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
