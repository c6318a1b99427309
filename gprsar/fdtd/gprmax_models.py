"""gprMax (FDTD) models of our scenes: input-file writer, single-threaded runner, output reader (SI units).

A `Scene` (flat terrain, horizontal layers, targets) and one TX/RX pair in local ENU become a gprMax 4 input
file. Two model kinds:
- 2D (`dims=2`, gprMax TM mode, invariant along ENU x): the FDTD plane is ENU (y, z); FDTD X = y - y_min,
  FDTD Y = z - z_min, and the field is E_z(FDTD) = E along ENU x, the radar's polarisation (body x with identity
  attitude), so TX-RX offsets along y are s-polarised as in the ray model. Targets must then be invariant along
  ENU x: lying cylinders and boxes with yaw 0 (their length is ignored: infinite in 2D), or spheres/disks, which
  become circles/rectangles (infinite rods/slabs).
- 3D (`dims=3`): FDTD (X, Y, Z) = ENU (x - x_min, y - y_min, z - z_min), x-directed Hertzian dipole and E_x.
The computational box `extent` is the physical region; gprMax's PML (`pml_cells` thick) is added outside it, and
the layers continue into the PML (so they act as infinite half-spaces). Positions are snapped to the grid
(`FdtdModel.tx_enu`/`rx_enu` are the snapped positions to give the ray model).
The source is gprMax's Ricker (current of a Hertzian dipole, peak 1 A at sqrt(2)/fc after its start), so the
radiated far field is -dI/dt / r in 3D and -D^(1/2) I / sqrt(r) in 2D (see compare.dipole_field).
Runs go through `python -m gprMax` in a subprocess with OMP_NUM_THREADS=1 (`#omp_threads: 1`) in a temporary
directory that is removed afterwards; `run_model` returns the receiver trace, `run_models` runs several such
single-threaded processes side by side (one per core: two on the 2-core CI machine).
"""

from __future__ import annotations

import hashlib
import math
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Hashable, TypeVar

import h5py
import numpy as np

from gprsar.scene import C0, Scene, SoilLayer, Target


@dataclass(frozen=True)
class FdtdSettings:
    """Grid and source of a gprMax model: cell [m], PML cells, time window [s], Ricker centre [Hz]."""

    dx: float = 0.002
    pml_cells: int = 15
    time_window: float = 6e-9
    fc: float = 1.5e9
    dims: int = 2


@dataclass(frozen=True)
class FdtdModel:
    """A written gprMax input (text) with the snapped antenna positions (ENU) it uses."""

    text: str
    tx_enu: np.ndarray  # [3] snapped TX position [m]
    rx_enu: np.ndarray  # [3] snapped RX position [m]
    component: str  # "Ez" (2D) or "Ex" (3D)
    settings: FdtdSettings
    n_cells: int  # cells including PML [-]


@dataclass(frozen=True)
class FdtdTrace:
    """A gprMax receiver trace: sample times [s] from the source start, field [V/m], solver wall time [s]."""

    t: np.ndarray
    trace: np.ndarray
    wall_s: float


def free_space(scene: Scene) -> Scene:
    """The same scene with air everywhere (reference run for removing the direct wave)."""
    return replace(scene, layers=(SoilLayer(eps_r=1.0, sigma=0.0),), targets=())


def without_targets(scene: Scene) -> Scene:
    """The scene without its targets (reference run for isolating target echoes)."""
    return replace(scene, targets=())


def _check_scene(scene: Scene) -> None:
    if scene.terrain.kind != "flat":
        raise ValueError(f"FDTD models need flat terrain, got terrain kind {scene.terrain.kind!r}")
    if scene.surface.rms_height > 0:
        raise ValueError("FDTD models need a smooth surface (surface.rms_height = 0)")
    if scene.clutter.density > 0:
        raise ValueError("FDTD models do not include clutter (clutter.density must be 0)")


def _material_line(name: str, eps_r: float, sigma: float) -> str:
    return f"#material: {eps_r:.10g} {sigma:.10g} 1 0 {name}"


def _snap(v: float, dx: float) -> float:
    return round(v / dx) * dx


def build_model(scene: Scene, tx_enu: np.ndarray, rx_enu: np.ndarray, extent: tuple[float, ...],
                settings: FdtdSettings, *, pec_ground: bool = False, title: str = "gprsar fdtd",
                voxels: tuple[tuple[str | Path, tuple[float, float, float]], ...] = ()) -> FdtdModel:
    """gprMax input for `scene` probed from tx_enu to rx_enu [m]; extent (y0, y1, z0, z1) in 2D or (x0, x1, y0, y1, z0, z1) in 3D [m].

    voxels (3D): gprMax voxel targets (HDF5 geometry, its JSON material database beside it, e.g. gprMax's
    LandmineModels) placed with the lower corner of their array at an ENU point [m], snapped to the grid."""
    _check_scene(scene)
    s = settings
    if s.dims not in (2, 3):
        raise ValueError(f"dims must be 2 or 3, got {s.dims}")
    if s.dx <= 0 or s.pml_cells < 1 or s.time_window <= 0 or s.fc <= 0:
        raise ValueError(f"bad FDTD settings {s}")
    dx, npml = s.dx, s.pml_cells
    pad = npml * dx
    tx = np.asarray(tx_enu, dtype=np.float64).copy()
    rx = np.asarray(rx_enu, dtype=np.float64).copy()
    if tx.shape != (3,) or rx.shape != (3,):
        raise ValueError("tx_enu and rx_enu must be 3-vectors")
    if s.dims == 2:
        if len(extent) != 4:
            raise ValueError("2D extent must be (y_min, y_max, z_min, z_max)")
        lo = np.array([0.0, extent[0], extent[2]])
        hi = np.array([0.0, extent[1], extent[3]])
        axes = (1, 2)
    else:
        if len(extent) != 6:
            raise ValueError("3D extent must be (x_min, x_max, y_min, y_max, z_min, z_max)")
        lo = np.array(extent[0::2], dtype=np.float64)
        hi = np.array(extent[1::2], dtype=np.float64)
        axes = (0, 1, 2)
    for a in axes:
        if not hi[a] > lo[a]:
            raise ValueError(f"extent must have min < max on every axis, got {extent}")
        for name, p in (("tx", tx), ("rx", rx)):
            if not lo[a] < p[a] < hi[a]:
                raise ValueError(f"{name} position {p} outside the model extent {extent}")
    if not (lo[2] < 0 < hi[2]):
        raise ValueError("the extent must contain the surface z = 0 with soil below and air above")
    # origin of FDTD coordinates (ENU of FDTD point 0) on the grid, with the surface on a grid plane
    org = np.array([_snap(lo[a] - pad, dx) if a in axes else 0.0 for a in range(3)])
    size = np.array([_snap(hi[a] + pad, dx) - org[a] if a in axes else 0.0 for a in range(3)])
    for p in (tx, rx):
        for a in axes:
            p[a] = org[a] + _snap(p[a] - org[a], dx)
    if s.dims == 2:
        tx[0] = rx[0] = 0.0

    def fx(p: np.ndarray) -> list[float]:  # ENU -> FDTD coordinates
        return [p[a] - org[a] for a in axes]

    def fmt(v: list[float]) -> str:
        return " ".join(f"{x:.6f}" for x in v) + (" inf" if s.dims == 2 else "")

    def box(zlo: float, zhi: float, hlo: list[float] | None = None, hhi: list[float] | None = None) -> str:
        # a box spanning the whole domain horizontally (or [hlo, hhi] horizontally) between ENU heights
        if s.dims == 2:
            y0, y1 = (0.0, size[1]) if hlo is None else (hlo[0] - org[1], hhi[0] - org[1])
            return f"{y0:.6f} {max(zlo - org[2], 0.0):.6f} 0 {y1:.6f} {min(zhi - org[2], size[2]):.6f} inf"
        x0, y0 = (0.0, 0.0) if hlo is None else (hlo[0] - org[0], hlo[1] - org[1])
        x1, y1 = (size[0], size[1]) if hhi is None else (hhi[0] - org[0], hhi[1] - org[1])
        return f"{x0:.6f} {y0:.6f} {max(zlo - org[2], 0.0):.6f} {x1:.6f} {y1:.6f} {min(zhi - org[2], size[2]):.6f}"

    comp = "z" if s.dims == 2 else "x"
    dom = " ".join(f"{size[a]:.6f}" for a in axes) + (" inf" if s.dims == 2 else "")
    lines = [f"#title: {title}"]
    if s.dims == 2:
        lines.append("#domain_mode: TM")
    lines += [f"#domain: {dom}", f"#dx_dy_dz: {dx:g} {dx:g} {dx:g}", f"#time_window: {s.time_window:.6g}",
              (f"#pml_cells: {npml} {npml} 0 {npml} {npml} 0" if s.dims == 2 else f"#pml_cells: {npml}"),
              "#omp_threads: 1",
              f"#waveform: ricker 1 {s.fc:.10g} pulse",
              f"#hertzian_dipole: {comp} {fmt(fx(tx))} pulse", f"#rx: {fmt(fx(rx))}"]
    # soil layers (air above z = 0 is the background)
    z_bot_domain = org[2]
    top = 0.0
    for i, lay in enumerate(scene.layers):
        z_hi = -top
        z_lo = z_bot_domain if lay.thickness is None else -(top + lay.thickness)
        if lay.thickness is None and i != len(scene.layers) - 1:
            raise ValueError(f"layer {i} has no thickness but is not the last layer")
        if pec_ground:
            lines.append(f"#box: {box(z_bot_domain, 0.0)} pec")
            break
        if lay.eps_r < 1 or lay.sigma < 0:
            raise ValueError(f"layer {i}: need eps_r >= 1 and sigma >= 0, got {lay.eps_r}, {lay.sigma}")
        if not (lay.eps_r == 1.0 and lay.sigma == 0.0):
            lines.append(_material_line(f"soil{i}", lay.eps_r, lay.sigma))
            lines.append(f"#box: {box(max(z_lo, z_bot_domain), z_hi)} soil{i}")
        if lay.thickness is None:
            break
        top += lay.thickness
    for k, tg in enumerate(scene.targets):
        lines += _target_lines(tg, k, fx, s.dims)
    for path, corner in voxels:
        if s.dims != 3:
            raise ValueError("voxel targets need a 3D model")
        path = Path(path).resolve()
        if not path.exists():
            raise ValueError(f"voxel geometry {path} not found")
        with h5py.File(path, "r") as f:
            db = str(f.attrs.get("MaterialDatabase", ""))
            cell = np.asarray(f.attrs["dx_dy_dz"], dtype=np.float64)
        if not (path.with_name(f"{db}.json").exists() and np.allclose(cell, dx)):
            raise ValueError(f"voxel geometry {path}: needs {db}.json beside it and {dx} m cells (has {cell})")
        p = [_snap(v, dx) for v in fx(np.asarray(corner, dtype=np.float64))]
        lines.append(f"#geometry_objects_read: {p[0]:.6f} {p[1]:.6f} {p[2]:.6f} {path} {db}")
    n_cells = int(np.prod([round(size[a] / dx) for a in axes]))
    return FdtdModel("\n".join(lines) + "\n", tx, rx, "Ez" if s.dims == 2 else "Ex", s, n_cells)


def _target_lines(tg: Target, k: int | str, fx, dims: int) -> list[str]:
    """gprMax geometry lines of one target (metal -> pec, dielectric -> its own material "target<k>"; a layered
    interior -> one slab per layer, top to bottom, materials "target<k>_<layer>")."""
    if tg.interior:
        if tg.material != "dielectric":
            raise ValueError(f"target {tg.label!r}: a layered interior needs a dielectric target")
        out, top = [], 0.0
        for j, (h, eps) in enumerate(tg.interior):
            layer = replace(tg, depth=tg.depth + top, height=h, eps_r=eps, interior=())
            out += _target_lines(layer, f"{k}_{j}", fx, dims)
            top += h
        return out
    if tg.material == "metal":
        mat, out = "pec", []
    else:
        mat = f"target{k}"
        out = [_material_line(mat, tg.eps_r, tg.sigma)]
    z_top = -tg.depth
    c = np.array([tg.x, tg.y, 0.0])
    lying = tg.shape == "cylinder" and tg.length > 0
    if dims == 2:
        if tg.shape in ("box",) or lying:
            if abs(math.sin(math.radians(tg.yaw_deg))) > 1e-9 or tg.tilt_deg != 0:
                raise ValueError(f"2D target {tg.label!r} must lie along ENU x (yaw 0, no tilt)")
        if tg.shape == "sphere" or lying:
            r = tg.diameter / 2
            p = fx(c + [0, 0, z_top - r])
            out.append(f"#cylinder: {p[0]:.6f} {p[1]:.6f} 0 {p[0]:.6f} {p[1]:.6f} inf {r:.6f} {mat}")
        else:
            half = tg.diameter / 2 if tg.shape in ("disk", "cylinder") else tg.width / 2
            p0 = fx(c + [0, -half, z_top - tg.height])
            p1 = fx(c + [0, half, z_top])
            out.append(f"#box: {p0[0]:.6f} {p0[1]:.6f} 0 {p1[0]:.6f} {p1[1]:.6f} inf {mat}")
        return out
    if tg.tilt_deg != 0:
        raise ValueError(f"3D FDTD target {tg.label!r}: tilt is not modelled")
    if tg.shape == "sphere":
        r = tg.diameter / 2
        p = fx(c + [0, 0, z_top - r])
        out.append(f"#sphere: {p[0]:.6f} {p[1]:.6f} {p[2]:.6f} {r:.6f} {mat}")
    elif tg.shape in ("disk", "cylinder") and not lying:
        r = tg.diameter / 2
        p0, p1 = fx(c + [0, 0, z_top - tg.height]), fx(c + [0, 0, z_top])
        out.append(f"#cylinder: {p0[0]:.6f} {p0[1]:.6f} {p0[2]:.6f} {p1[0]:.6f} {p1[1]:.6f} {p1[2]:.6f} {r:.6f} {mat}")
    elif lying:
        r = tg.diameter / 2
        yaw = math.radians(tg.yaw_deg)
        u = np.array([math.cos(yaw), math.sin(yaw), 0.0]) * tg.length / 2
        p0, p1 = fx(c + [0, 0, z_top - r] - u), fx(c + [0, 0, z_top - r] + u)
        out.append(f"#cylinder: {p0[0]:.6f} {p0[1]:.6f} {p0[2]:.6f} {p1[0]:.6f} {p1[1]:.6f} {p1[2]:.6f} {r:.6f} {mat}")
    elif tg.shape == "box":
        if abs(math.sin(2 * math.radians(tg.yaw_deg))) > 1e-9:
            raise ValueError(f"3D FDTD box {tg.label!r} must be axis-aligned (yaw 0 or 90 deg)")
        hx, hy = tg.footprint_half_extents()
        p0, p1 = fx(c + [-hx, -hy, z_top - tg.height]), fx(c + [hx, hy, z_top])
        out.append(f"#box: {p0[0]:.6f} {p0[1]:.6f} {p0[2]:.6f} {p1[0]:.6f} {p1[1]:.6f} {p1[2]:.6f} {mat}")
    else:
        raise ValueError(f"unknown target shape {tg.shape!r}")
    return out


def run_model(model: FdtdModel, timeout_s: float = 300.0, keep_dir: str | Path | None = None) -> FdtdTrace:
    """Run gprMax single-threaded on `model` in a temporary directory; the receiver trace (t [s], field [V/m]).

    Developer option: if the environment variable GPRSAR_FDTD_CACHE names a directory, outputs are stored there
    keyed by the SHA-256 of the input text and reused (CI never sets it, so CI runs everything afresh).
    """
    cache = os.environ.get("GPRSAR_FDTD_CACHE")
    if cache:
        key = hashlib.sha256(model.text.encode()).hexdigest()[:24]
        hit = Path(cache) / f"{key}.npz"
        if hit.exists():
            z = np.load(hit)
            return FdtdTrace(z["t"], z["trace"], float(z["wall_s"]))
        res = _run_uncached(model, timeout_s, keep_dir)
        Path(cache).mkdir(parents=True, exist_ok=True)
        np.savez(hit, t=res.t, trace=res.trace, wall_s=res.wall_s)
        return res
    return _run_uncached(model, timeout_s, keep_dir)


K = TypeVar("K", bound=Hashable)


def run_models(models: dict[K, FdtdModel], timeout_s: float = 300.0, workers: int | None = None
               ) -> dict[K, FdtdTrace]:
    """Run several models, each single-threaded, `workers` at a time (default: min(2, CPU count)); traces by key."""
    n = workers if workers is not None else min(2, os.cpu_count() or 1)
    if n < 1:
        raise ValueError(f"workers must be >= 1, got {n}")
    with ThreadPoolExecutor(max_workers=n) as pool:
        futures = {key: pool.submit(run_model, m, timeout_s) for key, m in models.items()}
        return {key: fut.result() for key, fut in futures.items()}


def _run_uncached(model: FdtdModel, timeout_s: float, keep_dir: str | Path | None) -> FdtdTrace:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    with tempfile.TemporaryDirectory(prefix="gprsar_fdtd_") as tmp:
        work = Path(keep_dir) if keep_dir is not None else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        inp = work / "model.in"
        inp.write_text(model.text)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "gprMax", str(inp), "--hide-progress-bars", "--log-level", "30"],
                              cwd=work, env=env, capture_output=True, text=True, timeout=timeout_s)
        wall = time.perf_counter() - t0
        out = work / "model.h5"
        if proc.returncode != 0 or not out.exists():
            tail = (proc.stdout + proc.stderr)[-3000:]
            raise RuntimeError(f"gprMax failed (exit {proc.returncode}):\n{tail}")
        t, y = read_output(out, model.component)
    return FdtdTrace(t, y, wall)


def read_output(path: str | Path, component: str, rx: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(t [s], field [V/m]) of receiver `rx` (1-based) and `component` ("Ez", "Ex", ...) from a gprMax .h5/.out file."""
    with h5py.File(path, "r") as f:
        grp = f"rxs/rx{rx}"
        if grp not in f:
            raise ValueError(f"{path}: no receiver {grp}")
        if component not in f[grp]:
            raise ValueError(f"{path}: receiver {grp} has no component {component!r}")
        ds = f[grp][component]
        y = np.asarray(ds[...], dtype=np.float64)
        dt = float(ds.attrs.get("SampleInterval", f.attrs["dt"]))
        off = float(ds.attrs.get("TimeSampleOffset", 0.0))
    return off + dt * np.arange(y.size), y


def time_step(settings: FdtdSettings) -> float:
    """gprMax's Courant time step [s] for the settings' cell (CFL factor 1)."""
    return settings.dx / (C0 * math.sqrt(settings.dims))
