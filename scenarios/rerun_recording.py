"""Rerun (.rrd) recording of a run: area, targets, flown and planned path, A-/B-scans, image slices, detections.

Writes a file only (`RecordingStream.save`): no viewer is spawned and nothing goes over the network. Open it
with `rerun runs/<name>/recording.rrd`. Entity tree (world frame = local ENU, z up, metres):
  world/area, world/targets, world/planned_path, world/flown_path, world/drone (Transform3D over time),
  world/drone/body, world/wind (Arrows3D over time), world/detections, plots/height_m, plots/wind_speed_m_s,
  radar/ascan (BarChart over time, abscissa in ns), radar/bscan (Tensor, timeline "sweep"),
  image/slice (Image, timeline "depth_mm").
Timelines: "time" (flight time, s), "sweep" (sweep index), "depth_mm" (image slice depth below the surface).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rerun as rr

from gprsar.image import Image3D
from gprsar.scene import Target

TIME = "time"
_MAX_PATH_POINTS = 20_000


def _wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """Quaternions (w, x, y, z) [M, 4] as rerun's (x, y, z, w)."""
    return np.ascontiguousarray(np.asarray(q, dtype=np.float64)[:, [1, 2, 3, 0]])


def _check_rows(name: str, a: np.ndarray, n: int, tail: tuple[int, ...]) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.shape != (n, *tail):
        raise ValueError(f"{name}: expected shape {[n, *tail]}, got {list(a.shape)}")
    return a


def _decimate(n: int, max_n: int) -> np.ndarray:
    """At most max_n indices spread evenly over range(n), first and last included."""
    if n <= max_n:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, max_n)).astype(np.int64))


def target_box(target: Target) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre (ENU, flat ground) [m], half sizes [m] and rotation quaternion (x, y, z, w) of a target's box."""
    r = target.diameter / 2.0
    if target.shape in ("disk",) or (target.shape == "cylinder" and target.length <= 0):
        half = (r, r, target.height / 2.0)
    elif target.shape == "sphere":
        half = (r, r, r)
    elif target.shape == "cylinder":
        half = (target.length / 2.0, r, r)
    else:
        half = (target.length / 2.0, target.width / 2.0, target.height / 2.0)
    yaw = math.radians(target.yaw_deg)
    quat = np.array([0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)])
    centre = np.array([target.x, target.y, -target.depth - target.vertical_extent() / 2.0])
    return centre, np.array(half), quat


class RerunRecorder:
    """Writes one run's visual record to an .rrd file; call `close` (or use `with`) to finish the file."""

    def __init__(self, path: str | Path, *, application_id: str = "gprsar-twin", recording_id: str | None = None,
                 name: str | None = None) -> None:
        """Open the recording file at `path` (parent folder must exist) and log the world frame (ENU, z up)."""
        self.path = Path(path)
        if not self.path.parent.is_dir():
            raise ValueError(f"{self.path.parent} does not exist (RerunRecorder writes {self.path.name} into it)")
        self.rec = rr.RecordingStream(application_id, recording_id=recording_id)
        self.rec.save(self.path)
        self.rec.set_log_time_enabled(False)  # only simulation timelines; repeatable files
        if name:
            self.rec.send_recording_name(name)
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._closed = False

    def log_area(self, area: tuple[float, float, float, float], targets: Sequence[Target] = ()) -> None:
        """Investigation domain (x_min, x_max, y_min, y_max) [m] as a rectangle at z = 0 and the targets as boxes."""
        x0, x1, y0, y1 = (float(v) for v in area)
        if not (x0 < x1 and y0 < y1):
            raise ValueError(f"area must be (x_min, x_max, y_min, y_max) with min < max, got {area}")
        self.rec.reset_time()
        rect = [[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0], [x0, y0, 0.0]]
        self.rec.log("world/area", rr.LineStrips3D([rect], colors=[[200, 200, 200]], labels=["area"]), static=True)
        if targets:
            boxes = [target_box(t) for t in targets]
            self.rec.log("world/targets", rr.Boxes3D(
                centers=[b[0] for b in boxes], half_sizes=[b[1] for b in boxes],
                quaternions=[rr.Quaternion(xyzw=b[2]) for b in boxes],
                labels=[t.id or t.label for t in targets],
                colors=[[230, 160, 40] if t.material == "metal" else [80, 170, 230] for t in targets],
            ), static=True)

    def log_flight(self, t: np.ndarray, pos_enu: np.ndarray, q_body_to_enu: np.ndarray,
                   wind_enu: np.ndarray | None = None, planned_path: np.ndarray | Sequence[np.ndarray] | None = None
                   ) -> None:
        """Drone pose over flight time t [s] (pos_enu [M, 3] m, q (w, x, y, z)); wind [M, 3] m/s; path [K, 3] m."""
        t = np.asarray(t, dtype=np.float64)
        if t.ndim != 1 or len(t) == 0 or not np.all(np.isfinite(t)):
            raise ValueError("t: expected a non-empty 1-D array of finite times [s]")
        m = len(t)
        pos = _check_rows("pos_enu", pos_enu, m, (3,))
        q = _check_rows("q_body_to_enu", q_body_to_enu, m, (4,))
        self.rec.reset_time()
        times = [rr.TimeColumn(TIME, duration=t)]
        self.rec.send_columns("world/drone", indexes=times,
                              columns=rr.Transform3D.columns(translation=pos, quaternion=_wxyz_to_xyzw(q)))
        self.rec.log("world/drone/body", rr.Boxes3D(half_sizes=[[0.35, 0.35, 0.08]], colors=[[90, 90, 90]]),
                     static=True)
        keep = _decimate(m, _MAX_PATH_POINTS)
        self.rec.log("world/flown_path", rr.LineStrips3D([pos[keep]], colors=[[60, 200, 60]]), static=True)
        self.rec.send_columns("plots/height_m", indexes=times, columns=rr.Scalars.columns(scalars=pos[:, 2]))
        if wind_enu is not None:
            wind = _check_rows("wind_enu", wind_enu, m, (3,))
            self.rec.send_columns("world/wind", indexes=times,
                                  columns=rr.Arrows3D.columns(vectors=wind, origins=pos))
            self.rec.send_columns("plots/wind_speed_m_s", indexes=times,
                                  columns=rr.Scalars.columns(scalars=np.linalg.norm(wind, axis=1)))
        if planned_path is not None:
            strips = [planned_path] if isinstance(planned_path, np.ndarray) and planned_path.ndim == 2 else \
                list(planned_path)
            strips = [np.asarray(s, dtype=np.float64) for s in strips]
            if any(s.ndim != 2 or s.shape[1] != 3 for s in strips):
                raise ValueError("planned_path: expected [K, 3] points or a list of such strips")
            self.rec.log("world/planned_path", rr.LineStrips3D(strips, colors=[[220, 60, 60]]), static=True)

    def log_ascans(self, t: np.ndarray, samples: np.ndarray, dt: float, *, t0: float = 0.0,
                   max_scans: int = 300) -> int:
        """Up to `max_scans` A-scans (samples [N, Ns], sample interval dt [s]) at their times t [s]; returns count."""
        t = np.asarray(t, dtype=np.float64)
        samples = np.asarray(samples)
        if samples.ndim != 2 or t.shape != (samples.shape[0],):
            raise ValueError(f"samples [N, Ns] and t [N] disagree: {list(samples.shape)} vs {list(t.shape)}")
        if not dt > 0:
            raise ValueError(f"dt must be positive [s], got {dt}")
        self.rec.reset_time()
        fast_ns = (t0 + dt * np.arange(samples.shape[1])) * 1e9
        idx = _decimate(len(t), max_scans)
        for i in idx:
            self.rec.set_time(TIME, duration=float(t[i]))
            self.rec.log("radar/ascan", rr.BarChart(samples[i].astype(np.float32), abscissa=fast_ns))
        self.rec.reset_time()
        return len(idx)

    def log_bscan(self, sweep_index: int, bscan_image: np.ndarray) -> None:
        """B-scan of one sweep, [Ns fast-time samples, M traces], on the "sweep" timeline."""
        b = np.asarray(bscan_image)
        if b.ndim != 2 or b.size == 0:
            raise ValueError(f"bscan_image: expected a non-empty [Ns, M] array, got shape {list(b.shape)}")
        self.rec.reset_time()
        self.rec.set_time("sweep", sequence=int(sweep_index))
        self.rec.log("radar/bscan", rr.Tensor(b.astype(np.float32), dim_names=["sample", "trace"]))
        self.rec.reset_time()

    def log_image_slices(self, image: Image3D, *, db_range: float = 40.0) -> int:
        """Each horizontal slice of |image| as a grey image (dB of the volume peak, floor -db_range) per depth."""
        mag = np.asarray(image.magnitude, dtype=np.float64)
        if mag.ndim != 3 or mag.shape != (len(image.x), len(image.y), len(image.z)):
            raise ValueError(f"image data {list(mag.shape)} does not match its axes "
                             f"[{len(image.x)}, {len(image.y)}, {len(image.z)}]")
        if not db_range > 0:
            raise ValueError(f"db_range must be positive [dB], got {db_range}")
        peak = float(mag.max()) if mag.size else 0.0
        with np.errstate(divide="ignore"):
            db = 20.0 * np.log10(mag / peak) if peak > 0 else np.full(mag.shape, -np.inf)
        grey = np.round(255.0 * np.clip(1.0 + db / db_range, 0.0, 1.0)).astype(np.uint8)
        self.rec.reset_time()
        for k, z in enumerate(image.z):
            self.rec.set_time("depth_mm", sequence=int(round(-float(z) * 1000.0)))
            # rows = y decreasing (along-track up), columns = x increasing
            self.rec.log("image/slice", rr.Image(np.ascontiguousarray(grey[:, ::-1, k].T)))
        self.rec.reset_time()
        return len(image.z)

    def log_detections(self, xyz: np.ndarray, score: np.ndarray) -> None:
        """Detections at xyz [K, 3] m ENU with scores [K] (labels show the score)."""
        xyz = np.asarray(xyz, dtype=np.float64)
        if xyz.size == 0:
            xyz = xyz.reshape(0, 3)
        score = np.asarray(score, dtype=np.float64)
        if xyz.ndim != 2 or xyz.shape[1] != 3 or score.shape != (len(xyz),):
            raise ValueError(f"xyz [K, 3] and score [K] disagree: {list(xyz.shape)} vs {list(score.shape)}")
        s = (score - score.min()) / (np.ptp(score) or 1.0) if len(score) else score
        colors = np.column_stack([255 * np.ones_like(s), 200 * (1 - s), 40 * np.ones_like(s)]).astype(np.uint8)
        self.rec.reset_time()
        self.rec.log("world/detections", rr.Points3D(xyz, radii=0.03, colors=colors,
                                                     labels=[f"{v:.3g}" for v in score]), static=True)

    def close(self) -> None:
        """Flush and finish the .rrd file; idempotent."""
        if self._closed:
            return
        self._closed = True
        self.rec.flush()
        self.rec.disconnect()

    def __enter__(self) -> "RerunRecorder":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
