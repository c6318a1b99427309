"""Read and write the gprsar HDF5 dataset (format "gprsar-dataset", version 1; layout in gprsar/DATASET.md).

The dataset is the one boundary between how the data was made (simulation, bench, another tool) and the
processing chain. `DatasetWriter` appends chunks of A-scans to resizable datasets in SWMR mode and updates the
root attribute `n_scans_complete` after each flushed chunk, so a file whose writer was killed still reads back
every chunk reported complete. `read_dataset` validates the layout and returns `ScanRecords`; `DatasetReader` /
`iter_chunks` follow a file that is still being written (live / HIL mode).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import time as _time
import warnings
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from gprsar.io.records import ScanRecords
from gprsar.scene import Clutter, Scene, SoilLayer, Surface, Target, Terrain

logger = logging.getLogger(__name__)

FORMAT_NAME = "gprsar-dataset"
FORMAT_VERSION = 1  # newest version this module reads and the version it writes
LIBVER = ("v110", "v110")  # HDF5 >= 1.10 can read the files; v110 is the lowest bound that supports SWMR

OPTIONAL_SCAN_FIELDS = ("attitude", "height_agl", "sweep", "direction")
_RESERVED_ROOT_ATTRS = ("format", "version", "n_scans_complete", "writer_open")

# per-scan datasets: name -> (dtype, trailing shape; "Ns"/"Nr" are resolved from the header)
_SCAN_SPEC: dict[str, tuple[np.dtype, tuple[Any, ...]]] = {
    "samples": (np.dtype(np.float32), ("Ns",)),
    "time": (np.dtype(np.float64), ()),
    "channel": (np.dtype(np.int16), ()),
    "tx_pos": (np.dtype(np.float64), (3,)),
    "rx_pos": (np.dtype(np.float64), (3,)),
    "flags": (np.dtype(np.uint8), ()),
    "raw_samples": (np.dtype(np.float32), ("Nr",)),
    "attitude": (np.dtype(np.float64), (4,)),
    "height_agl": (np.dtype(np.float64), ()),
    "sweep": (np.dtype(np.int32), ()),
    "direction": (np.dtype(np.int8), ()),
}
_REQUIRED_SCAN_FIELDS = ("samples", "time", "channel", "tx_pos", "rx_pos", "flags")
_SCAN_UNITS = {
    "samples": ("1", "impulse response amplitude (after early preprocessing)"),
    "raw_samples": ("1", "raw M-sequence receiver samples (before correlation)"),
    "time": ("s", "acquisition time"),
    "channel": ("1", "row of /radar/channels"),
    "tx_pos": ("m", "TX phase centre, local ENU, z = 0 at the nominal soil surface"),
    "rx_pos": ("m", "RX phase centre, local ENU, z = 0 at the nominal soil surface"),
    "flags": ("1", "bit field, see gprsar.io.flags"),
    "attitude": ("1", "q_body_to_enu (w, x, y, z), body frame FLU"),
    "height_agl": ("m", "rangefinder height above ground, nan = dropout"),
    "sweep": ("1", "sweep index"),
    "direction": ("1", "+1 forward, -1 backward, 0 off-sweep"),
}

# columns of /truth/targets: every field of gprsar.scene.Target (tests check the lists stay complete)
TARGET_STR_COLUMNS = ("label", "id", "shape", "material")
TARGET_FLOAT_COLUMNS = ("x", "y", "depth", "eps_r", "sigma", "diameter", "height", "length", "width",
                        "yaw_deg", "tilt_deg")
_TARGET_UNITS = {"x": "m", "y": "m", "depth": "m", "eps_r": "1", "sigma": "S/m", "diameter": "m", "height": "m",
                 "length": "m", "width": "m", "yaw_deg": "deg", "tilt_deg": "deg"}
_FLIGHT_SPEC = {  # known /truth/flight arrays: name -> (trailing shape, length key)
    "t": ((), "t"), "pos_enu": ((3,), "t"), "q_body_to_enu": ((4,), "t"), "vel_enu": ((3,), "t"),
    "measured_t": ((), "measured_t"), "measured_pos_enu": ((3,), "measured_t"),
}


class DatasetFormatError(ValueError):
    """The file is not a valid gprsar dataset (wrong file type, version, layout, dtype or shape)."""


class DatasetOpenError(DatasetFormatError):
    """The file is not (yet) a readable HDF5 file: not HDF5, or locked / half-created by its writer."""


class IncompleteDatasetWarning(UserWarning):
    """The file holds rows beyond `n_scans_complete` (writer killed mid-chunk); they were ignored."""


# ----------------------------------------------------------------------------------------------------------
# truth helpers: Targets and Scene <-> HDF5 form
# ----------------------------------------------------------------------------------------------------------

def targets_to_table(targets: Sequence[Target]) -> dict[str, np.ndarray]:
    """Column table of targets (str columns as object arrays, float columns float64; sizes in m, angles deg)."""
    table: dict[str, np.ndarray] = {}
    for name in TARGET_STR_COLUMNS:
        table[name] = np.array([str(getattr(t, name)) for t in targets], dtype=object)
    for name in TARGET_FLOAT_COLUMNS:
        table[name] = np.array([float(getattr(t, name)) for t in targets], dtype=np.float64)
    return table


def targets_from_table(table: Mapping[str, Any]) -> tuple[Target, ...]:
    """Rebuild gprsar.scene.Target objects from a column table; missing optional columns take their defaults."""
    lengths = {k: len(v) for k, v in table.items()}
    if len(set(lengths.values())) > 1:
        raise DatasetFormatError(f"/truth/targets columns have different lengths: {lengths}")
    n = next(iter(lengths.values()), 0)
    required = [f.name for f in dataclasses.fields(Target) if f.default is dataclasses.MISSING]
    missing = [k for k in required if k not in table]
    if missing and n > 0:
        raise DatasetFormatError(f"/truth/targets lacks required column(s) {missing}")
    out = []
    for i in range(n):
        kw: dict[str, Any] = {}
        for name in TARGET_STR_COLUMNS:
            if name in table:
                v = table[name][i]
                kw[name] = v.decode() if isinstance(v, bytes) else str(v)
        for name in TARGET_FLOAT_COLUMNS:
            if name in table:
                kw[name] = float(table[name][i])
        out.append(Target(**kw))
    return tuple(out)


def scene_to_json(scene: Scene | Mapping[str, Any]) -> str:
    """JSON text of a Scene (dataclasses.asdict) or of an already plain dict."""
    d = dataclasses.asdict(scene) if dataclasses.is_dataclass(scene) else dict(scene)
    return json.dumps(d, sort_keys=True)


def scene_from_dict(d: Mapping[str, Any]) -> Scene:
    """Rebuild a gprsar.scene.Scene from its dataclasses.asdict form; ValueError on unknown keys."""
    try:
        terrain = dict(d.get("terrain", {}))
        if "rut_centres_x" in terrain:
            terrain["rut_centres_x"] = tuple(float(v) for v in terrain["rut_centres_x"])
        return Scene(
            layers=tuple(SoilLayer(**layer) for layer in d["layers"]) if "layers" in d else Scene().layers,
            terrain=Terrain(**terrain),
            surface=Surface(**d.get("surface", {})),
            clutter=Clutter(**d.get("clutter", {})),
            targets=tuple(Target(**t) for t in d.get("targets", [])),
            **{k: v for k, v in d.items() if k not in ("layers", "terrain", "surface", "clutter", "targets")},
        )
    except TypeError as exc:
        raise ValueError(f"scene dict does not match gprsar.scene.Scene: {exc}") from exc


def scene_from_json(text: str) -> Scene | dict[str, Any]:
    """Scene from the /truth scene JSON; a dict (with a warning) if it does not match this Scene class."""
    d = json.loads(text)
    try:
        return scene_from_dict(d)
    except ValueError as exc:
        warnings.warn(f"/truth scene kept as a dict: {exc}", stacklevel=2)
        return d


# ----------------------------------------------------------------------------------------------------------
# writer
# ----------------------------------------------------------------------------------------------------------

def _as_array(name: str, value: Any, dtype: np.dtype, shape: tuple[int, ...]) -> np.ndarray:
    """`value` as an array of `dtype` and exactly `shape` (-1 = any length); ValueError naming `name` otherwise."""
    a = np.asarray(value)
    if a.ndim != len(shape) or any(s != -1 and s != d for s, d in zip(shape, a.shape)):
        want = "[" + ", ".join("N" if s == -1 else str(s) for s in shape) + "]"
        raise ValueError(f"{name}: expected shape {want}, got {list(a.shape)}")
    if dtype.kind in "iu" and a.size:
        integral = a.dtype.kind in "iu" or (a.dtype.kind == "f" and bool(np.all(np.isfinite(a)))
                                            and bool(np.all(a == np.round(a))))
        if not integral:
            raise ValueError(f"{name}: expected integers ({dtype}), got dtype {a.dtype}")
        info = np.iinfo(dtype)
        if a.min() < info.min or a.max() > info.max:
            raise ValueError(f"{name}: values outside the range of {dtype} [{info.min}, {info.max}]")
    elif dtype.kind == "f" and a.size and a.dtype.kind not in "fiu":
        raise ValueError(f"{name}: expected real numbers ({dtype}), got dtype {a.dtype}")
    return a.astype(dtype, copy=False)


def _check_attr_value(key: str, value: Any) -> Any:
    """A root attribute value HDF5 can hold (str, bool, int, float, numeric 1-D array); ValueError otherwise."""
    if not isinstance(key, str) or not key or "/" in key:
        raise ValueError(f"attribute name {key!r} must be a non-empty string without '/'")
    if key in _RESERVED_ROOT_ATTRS:
        raise ValueError(f"attribute name {key!r} is reserved by the format")
    if isinstance(value, (str, bool, int, float, np.generic)):
        return value
    if isinstance(value, (list, tuple, np.ndarray)):
        a = np.asarray(value)
        if a.ndim == 1 and a.dtype.kind in "biuf":
            return a
    raise ValueError(f"attribute {key!r}: {type(value).__name__} is not storable (use str, number, bool or a "
                     f"1-D numeric array; store structures as JSON text)")


def _attr_to_python(value: Any) -> Any:
    """HDF5 attribute value as a plain Python value (numpy scalars unwrapped, bytes decoded)."""
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _check_radar_tables(channels: Any, tx_offset_body: Any,
                        rx_offset_body: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Checked (channels int16 [C, 2], tx_offset_body [T, 3] m, rx_offset_body [R, 3] m); ValueError otherwise."""
    tx_offset_body = _as_array("tx_offset_body", tx_offset_body, np.dtype(np.float64), (-1, 3))
    rx_offset_body = _as_array("rx_offset_body", rx_offset_body, np.dtype(np.float64), (-1, 3))
    channels = _as_array("channels", channels, np.dtype(np.int16), (-1, 2))
    if len(tx_offset_body) == 0 or len(rx_offset_body) == 0 or len(channels) == 0:
        raise ValueError("channels, tx_offset_body and rx_offset_body must each have at least one row")
    if channels.min() < 0 or channels[:, 0].max() >= len(tx_offset_body) or \
            channels[:, 1].max() >= len(rx_offset_body):
        raise ValueError(f"channels: tx/rx ids must lie in [0, {len(tx_offset_body)}) / "
                         f"[0, {len(rx_offset_body)})")
    for name, v in (("tx_offset_body", tx_offset_body), ("rx_offset_body", rx_offset_body)):
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name} must be finite")
    return channels, tx_offset_body, rx_offset_body


def _check_sampling(dt: float, t0: float, f_min: float, f_max: float, n_samples: int) -> None:
    """ValueError unless dt > 0 [s], t0 finite [s], 0 <= f_min < f_max [Hz] and n_samples a positive integer."""
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive sample interval [s], got {dt}")
    if not math.isfinite(t0):
        raise ValueError(f"t0 must be finite [s], got {t0}")
    if not (math.isfinite(f_min) and math.isfinite(f_max) and 0 <= f_min < f_max):
        raise ValueError(f"need 0 <= f_min < f_max [Hz], got f_min={f_min}, f_max={f_max}")
    if int(n_samples) != n_samples or n_samples < 1:
        raise ValueError(f"n_samples must be a positive integer, got {n_samples}")


def _check_raw(raw_n_samples: int | None, raw_dt: float | None, mseq_code: Any) -> np.ndarray | None:
    """Checked M-sequence code (int8 +-1) when raw samples are stored (raw_dt [s] > 0), else None."""
    if raw_n_samples is None:
        if raw_dt is not None or mseq_code is not None:
            raise ValueError("raw_dt / mseq_code given without raw_n_samples")
        return None
    if int(raw_n_samples) != raw_n_samples or raw_n_samples < 1:
        raise ValueError(f"raw_n_samples must be a positive integer, got {raw_n_samples}")
    if raw_dt is None or not (math.isfinite(raw_dt) and raw_dt > 0):
        raise ValueError(f"raw_n_samples needs a positive raw_dt [s], got {raw_dt}")
    if mseq_code is None:
        raise ValueError("raw_n_samples needs mseq_code (the +-1 sequence early preprocessing correlates with)")
    mseq_code = _as_array("mseq_code", mseq_code, np.dtype(np.int8), (-1,))
    if len(mseq_code) == 0 or not np.all(np.abs(mseq_code) == 1):
        raise ValueError("mseq_code must be a non-empty sequence of +1/-1")
    return mseq_code


def _check_chunk_rows(chunk_rows: int | None, n_samples: int) -> int:
    """Rows per HDF5 chunk: the given positive integer, or ~1 MiB of float32 samples (16..4096 rows)."""
    if chunk_rows is None:
        chunk_rows = max(16, min(4096, (1 << 20) // (4 * n_samples)))  # ~1 MiB samples chunks
    if int(chunk_rows) != chunk_rows or chunk_rows < 1:
        raise ValueError(f"chunk_rows must be a positive integer, got {chunk_rows}")
    return chunk_rows


def _write_root_attrs(f: h5py.File, root_attrs: Mapping[str, Any]) -> None:
    """Format, version, completion counter, writer-open mark, then the caller's (checked) root attributes."""
    f.attrs["format"] = FORMAT_NAME
    f.attrs["version"] = np.int64(FORMAT_VERSION)
    f.attrs["n_scans_complete"] = np.int64(0)
    f.attrs["writer_open"] = np.int8(1)
    for k, v in root_attrs.items():
        f.attrs[k] = v


def _write_radar_group(f: h5py.File, *, dt: float, t0: float, f_min: float, f_max: float, channels: np.ndarray,
                       tx_offset_body: np.ndarray, rx_offset_body: np.ndarray, raw_dt: float | None,
                       mseq_code: np.ndarray | None) -> None:
    """/radar: sampling attributes [s, Hz], channel table, antenna offsets [m, body FLU], M-sequence code."""
    radar = f.create_group("radar")
    for k, v in (("dt", dt), ("t0", t0), ("f_min", f_min), ("f_max", f_max)):
        radar.attrs[k] = float(v)
    radar.create_dataset("channels", data=channels)
    radar.create_dataset("tx_offset_body", data=tx_offset_body).attrs["units"] = "m"
    radar.create_dataset("rx_offset_body", data=rx_offset_body).attrs["units"] = "m"
    if raw_dt is not None:
        radar.attrs["raw_dt"] = float(raw_dt)
        radar.create_dataset("mseq_code", data=mseq_code)


class DatasetWriter:
    """Appends A-scan chunks to a new gprsar dataset; SIGKILL-safe (HDF5 SWMR, `n_scans_complete` last)."""

    def __init__(
        self,
        path: str | Path,
        *,
        channels: np.ndarray,
        tx_offset_body: np.ndarray,
        rx_offset_body: np.ndarray,
        dt: float,
        t0: float,
        f_min: float,
        f_max: float,
        n_samples: int,
        attrs: Mapping[str, Any] | None = None,
        raw_n_samples: int | None = None,
        raw_dt: float | None = None,
        mseq_code: np.ndarray | None = None,
        optional: Sequence[str] = OPTIONAL_SCAN_FIELDS,
        chunk_rows: int | None = None,
        compression: str | None = None,
    ) -> None:
        """Create (truncate) `path` and its layout; times in s, frequencies in Hz, offsets in m (body FLU)."""
        self.path = Path(path)
        channels, tx_offset_body, rx_offset_body = _check_radar_tables(channels, tx_offset_body, rx_offset_body)
        _check_sampling(dt, t0, f_min, f_max, n_samples)
        unknown = set(optional) - set(OPTIONAL_SCAN_FIELDS)
        if unknown:
            raise ValueError(f"unknown optional field(s) {sorted(unknown)}; known: {OPTIONAL_SCAN_FIELDS}")
        self._raw = raw_n_samples is not None
        mseq_code = _check_raw(raw_n_samples, raw_dt, mseq_code)
        self.n_samples = int(n_samples)
        self.raw_n_samples = int(raw_n_samples) if self._raw else None
        self.optional = tuple(f for f in OPTIONAL_SCAN_FIELDS if f in optional)
        self.n_channels = len(channels)
        chunk_rows = _check_chunk_rows(chunk_rows, self.n_samples)
        root_attrs = {k: _check_attr_value(k, v) for k, v in (attrs or {}).items()}

        self._n = 0
        self._truth_rows: int | None = None
        self._pending_truth: dict[str, Any] | None = None
        self._swmr = False
        self._fields = list(_REQUIRED_SCAN_FIELDS) + (["raw_samples"] if self._raw else []) + list(self.optional)
        self._f: h5py.File | None = None
        self._tmp_path: Path | None = None
        self._ds: dict[str, h5py.Dataset] = {}
        self._create_layout(root_attrs, dict(dt=dt, t0=t0, f_min=f_min, f_max=f_max, channels=channels,
                                             tx_offset_body=tx_offset_body, rx_offset_body=rx_offset_body,
                                             raw_dt=raw_dt if self._raw else None, mseq_code=mseq_code),
                            int(chunk_rows), compression)
        logger.info("dataset %s created: %d channels, %d samples per scan, fields %s", self.path, self.n_channels,
                    self.n_samples, ", ".join(self._fields))

    def _create_layout(self, root_attrs: Mapping[str, Any], radar: Mapping[str, Any], chunk_rows: int,
                       compression: str | None) -> None:
        """Write root attributes, /radar and empty /scans to a new file under a temporary name."""
        # the layout is built under a temporary name and moved to `path` once complete (first append or close),
        # so a reader never sees a half-built file
        self._tmp_path = self.path.with_name(self.path.name + ".creating")
        self.path.unlink(missing_ok=True)
        f = h5py.File(self._tmp_path, "w", libver=LIBVER)
        self._f = f
        try:
            _write_root_attrs(f, root_attrs)
            _write_radar_group(f, **radar)
            self._ds = self._create_scan_datasets(f, chunk_rows, compression)
        except BaseException:
            f.close()
            self._tmp_path.unlink(missing_ok=True)
            raise

    def _create_scan_datasets(self, f: h5py.File, chunk_rows: int, compression: str | None) -> dict[str, h5py.Dataset]:
        """Empty resizable /scans datasets (rows of `chunk_rows` per HDF5 chunk) with their units."""
        scans = f.create_group("scans")
        out = {}
        for name in self._fields:
            dtype, tail = self._tail(name)
            ds = scans.create_dataset(name, shape=(0, *tail), maxshape=(None, *tail), dtype=dtype,
                                      chunks=(chunk_rows, *tail), compression=compression)
            ds.attrs["units"], ds.attrs["description"] = _SCAN_UNITS[name]
            out[name] = ds
        return out

    def _publish(self) -> None:
        """Move the finished layout from its temporary name to `path` (once)."""
        if self._tmp_path is not None:
            self._file().flush()
            self._tmp_path.replace(self.path)
            self._tmp_path = None

    def _tail(self, name: str) -> tuple[np.dtype, tuple[int, ...]]:
        dtype, tail = _SCAN_SPEC[name]
        sizes = {"Ns": self.n_samples, "Nr": self.raw_n_samples}
        return dtype, tuple(sizes[s] if isinstance(s, str) else s for s in tail)

    @property
    def n_scans(self) -> int:
        """Rows appended and flushed so far."""
        return self._n

    def _file(self) -> h5py.File:
        if self._f is None:
            raise ValueError(f"DatasetWriter for {self.path} is closed")
        return self._f

    def append(self, samples: np.ndarray, time: np.ndarray, channel: np.ndarray, tx_pos: np.ndarray,
               rx_pos: np.ndarray, flags: np.ndarray, **optional_arrays: np.ndarray) -> int:
        """Append one chunk of n scans (units as in DATASET.md), flush, then set n_scans_complete; returns it."""
        f = self._file()
        given = {"samples": samples, "time": time, "channel": channel, "tx_pos": tx_pos, "rx_pos": rx_pos,
                 "flags": flags, **optional_arrays}
        expected = set(self._fields)
        if set(given) != expected:
            extra, missing = sorted(set(given) - expected), sorted(expected - set(given))
            raise ValueError(f"append: missing field(s) {missing}, unexpected field(s) {extra} "
                             f"(this writer holds {self._fields})")
        n = int(np.asarray(time).shape[0]) if np.ndim(time) == 1 else -1
        if n < 0:
            raise ValueError(f"time: expected shape [N], got {list(np.shape(time))}")
        arrays = {}
        for name in self._fields:
            dtype, tail = self._tail(name)
            arrays[name] = _as_array(name, given[name], dtype, (n, *tail))
        if not np.all(np.isfinite(arrays["time"])):
            raise ValueError("time must be finite")
        for name in ("tx_pos", "rx_pos"):
            if not np.all(np.isfinite(arrays[name])):
                raise ValueError(f"{name} must be finite (flag bad positions in `flags` instead of using nan)")
        ch = arrays["channel"]
        if n and (ch.min() < 0 or ch.max() >= self.n_channels):
            raise ValueError(f"channel: values must be rows of channels, in [0, {self.n_channels})")
        if "attitude" in arrays and n:
            norm = np.linalg.norm(arrays["attitude"], axis=1)
            if not np.all(np.abs(norm - 1.0) < 1e-4):
                raise ValueError("attitude: q_body_to_enu rows must be unit quaternions (w, x, y, z)")
        if "direction" in arrays and n and not np.all(np.isin(arrays["direction"], (-1, 0, 1))):
            raise ValueError("direction: values must be +1, -1 or 0")
        if n == 0:
            return self._n
        if not self._swmr:
            f.swmr_mode = True  # from here on no new objects; readers may follow the file
            self._swmr = True
            self._publish()
        n0, n1 = self._n, self._n + n
        for name in self._fields:
            ds = self._ds[name]
            ds.resize(n1, axis=0)
            ds[n0:n1] = arrays[name]
        f.flush()  # data and extents reach the file before the completion counter moves
        f.attrs.modify("n_scans_complete", np.int64(n1))
        f.flush()
        self._n = n1
        return n1

    def write_truth(self, *, tx_pos: np.ndarray | None = None, rx_pos: np.ndarray | None = None,
                    targets: Sequence[Target] | None = None, scene: Scene | Mapping[str, Any] | None = None,
                    flight: Mapping[str, np.ndarray] | None = None) -> None:
        """Store simulation truth (true positions [N, 3] m ENU, targets, scene, flight arrays) under /truth.

        Called before the first `append`, it is written at once (and survives a kill of the writer); called
        later, it is written when the writer closes (HDF5 SWMR allows no new objects while appending).
        """
        self._file()
        if self._truth_rows is not None or self._pending_truth is not None:
            raise ValueError("write_truth was already called for this dataset")
        truth = _check_truth({"tx_pos": tx_pos, "rx_pos": rx_pos, "targets": targets, "scene": scene,
                              "flight": flight})
        rows = [len(truth[k]) for k in ("tx_pos", "rx_pos") if k in truth]
        self._truth_rows = rows[0] if rows else -1
        if self._swmr:
            self._pending_truth = truth
        else:
            self._write_truth_now(self._file(), truth)

    @staticmethod
    def _write_truth_now(f: h5py.File, truth: Mapping[str, Any]) -> None:
        g = f.create_group("truth")
        for k in ("tx_pos", "rx_pos"):
            if k in truth:
                g.create_dataset(k, data=truth[k]).attrs["units"] = "m"
        if "targets" in truth:
            tg = g.create_group("targets")
            for name, col in targets_to_table(truth["targets"]).items():
                if name in TARGET_STR_COLUMNS:
                    tg.create_dataset(name, data=col.astype(object), dtype=h5py.string_dtype())
                else:
                    tg.create_dataset(name, data=col).attrs["units"] = _TARGET_UNITS[name]
        if "scene" in truth:
            g.attrs["scene"] = scene_to_json(truth["scene"])
        if "flight" in truth:
            fg = g.create_group("flight")
            for k, v in truth["flight"].items():
                fg.create_dataset(k, data=v)

    def close(self) -> None:
        """Flush, mark the file closed (writer_open = 0) and write deferred truth; idempotent."""
        if self._f is None:
            return
        deferred = self._pending_truth
        try:
            self._publish()
            if deferred is None:
                self._f.attrs.modify("writer_open", np.int8(0))
            self._f.flush()
        finally:
            self._f.close()
            self._f = None
        if deferred is not None:  # SWMR forbids new objects: add /truth in an ordinary session, then mark closed
            with h5py.File(self.path, "r+", libver=LIBVER) as f2:
                self._write_truth_now(f2, deferred)
                f2.attrs.modify("writer_open", np.int8(0))
            self._pending_truth = None
        logger.info("dataset %s closed: %d scans", self.path, self._n)
        if self._truth_rows not in (None, -1) and self._truth_rows != self._n:
            raise ValueError(f"{self.path}: /truth positions have {self._truth_rows} rows but {self._n} scans were "
                             f"appended")

    def __enter__(self) -> "DatasetWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _check_truth(truth: Mapping[str, Any]) -> dict[str, Any]:
    """Validated copy of a truth dict (only the keys that are not None)."""
    allowed = {"tx_pos", "rx_pos", "targets", "scene", "flight"}
    unknown = set(truth) - allowed
    if unknown:
        raise ValueError(f"truth: unknown key(s) {sorted(unknown)}; allowed: {sorted(allowed)}")
    out: dict[str, Any] = {}
    for k in ("tx_pos", "rx_pos"):
        if truth.get(k) is not None:
            out[k] = _as_array(f"truth {k}", truth[k], np.dtype(np.float64), (-1, 3))
    if "tx_pos" in out and "rx_pos" in out and len(out["tx_pos"]) != len(out["rx_pos"]):
        raise ValueError("truth tx_pos and rx_pos must have the same number of rows")
    if truth.get("targets") is not None:
        targets = tuple(truth["targets"])
        if not all(isinstance(t, Target) for t in targets):
            raise ValueError("truth targets must be gprsar.scene.Target objects")
        out["targets"] = targets
    if truth.get("scene") is not None:
        scene = truth["scene"]
        if not (isinstance(scene, Scene) or isinstance(scene, Mapping)):
            raise ValueError("truth scene must be a gprsar.scene.Scene or a dict")
        out["scene"] = scene
    if truth.get("flight") is not None:
        flight: dict[str, np.ndarray] = {}
        for k, v in truth["flight"].items():
            if not isinstance(k, str) or not k or "/" in k:
                raise ValueError(f"truth flight: bad array name {k!r}")
            a = np.asarray(v)
            if a.dtype.kind not in "biuf":
                raise ValueError(f"truth flight {k}: expected a numeric array, got dtype {a.dtype}")
            if k in _FLIGHT_SPEC:
                tail, _ = _FLIGHT_SPEC[k]
                a = _as_array(f"truth flight {k}", a, np.dtype(np.float64), (-1, *tail))
            flight[k] = a
        for k, (_, len_key) in _FLIGHT_SPEC.items():
            if k in flight and (len_key not in flight or len(flight[k]) != len(flight[len_key])):
                raise ValueError(f"truth flight {k}: needs {len_key!r} of the same length")
        out["flight"] = flight
    return out


def write_dataset(path: str | Path, records: ScanRecords, *, chunk_rows: int | None = None,
                  compression: str | None = None) -> None:
    """Write `records` (and its truth) to a new gprsar dataset at `path`, appending in chunks."""
    optional = tuple(k for k in OPTIONAL_SCAN_FIELDS if getattr(records, k) is not None)
    raw = records.raw_samples is not None
    for name in ("samples",) + (("raw_samples",) if raw else ()):
        if np.ndim(getattr(records, name)) != 2:
            shape = list(np.shape(getattr(records, name)))
            raise ValueError(f"records.{name}: expected shape [N, samples], got {shape}")
    with DatasetWriter(
        path, channels=records.channels, tx_offset_body=records.tx_offset_body,
        rx_offset_body=records.rx_offset_body, dt=records.dt, t0=records.t0, f_min=records.f_min,
        f_max=records.f_max, n_samples=records.samples.shape[1],
        attrs=records.attrs, raw_n_samples=records.raw_samples.shape[1] if raw else None,
        raw_dt=records.raw_dt, mseq_code=records.mseq_code, optional=optional, chunk_rows=chunk_rows,
        compression=compression,
    ) as w:
        if records.truth:
            w.write_truth(**records.truth)
        n = records.n_scans
        step = max(w._ds["samples"].chunks[0] * 4, 1)
        names = ["samples", "time", "channel", "tx_pos", "rx_pos", "flags"]
        for a in range(0, n, step):
            b = min(n, a + step)
            extra = {k: getattr(records, k)[a:b] for k in optional}
            if raw:
                extra["raw_samples"] = records.raw_samples[a:b]
            w.append(*(getattr(records, k)[a:b] for k in names), **extra)


# ----------------------------------------------------------------------------------------------------------
# reader
# ----------------------------------------------------------------------------------------------------------

def _open_for_read(path: Path) -> h5py.File:
    """Open a gprsar dataset read-only, as a SWMR reader if its writer is still running or was killed."""
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    if not h5py.is_hdf5(path):
        raise DatasetOpenError(f"{path} is not a gprsar dataset (not an HDF5 file)")
    try:
        return h5py.File(path, "r")
    except OSError as plain_exc:
        try:
            return h5py.File(path, "r", swmr=True)
        except OSError as swmr_exc:
            raise DatasetOpenError(f"{path}: cannot open the HDF5 file ({plain_exc}; as SWMR reader: "
                                     f"{swmr_exc})") from swmr_exc


def _check_format(path: Path, f: h5py.File) -> None:
    fmt = _attr_to_python(f.attrs.get("format"))
    if fmt is None:
        raise DatasetFormatError(f"{path} is not a gprsar dataset (root attribute 'format' is missing)")
    if fmt != FORMAT_NAME:
        raise DatasetFormatError(f"{path} is not a gprsar dataset (root attribute 'format' is {fmt!r}, "
                                 f"expected {FORMAT_NAME!r})")
    version = _attr_to_python(f.attrs.get("version"))
    if not isinstance(version, int) or version < 1:
        raise DatasetFormatError(f"{path}: root attribute 'version' must be a positive integer, got {version!r}")
    if version > FORMAT_VERSION:
        raise DatasetFormatError(f"{path} is gprsar dataset version {version}, but this gprsar reads versions "
                                 f"up to {FORMAT_VERSION}; update gprsar-twin to read it")


def _dataset(path: Path, f: h5py.File, name: str, dtype: np.dtype, shape: tuple[Any, ...]) -> h5py.Dataset:
    """The dataset `name` checked against dtype kind/size and shape (ints fixed, None any, str = same as)."""
    if name not in f or not isinstance(f[name], h5py.Dataset):
        raise DatasetFormatError(f"{path}: required dataset {name} is missing")
    ds = f[name]
    if ds.dtype.kind != dtype.kind or ds.dtype.itemsize != dtype.itemsize:
        raise DatasetFormatError(f"{path}: dataset {name} has dtype {ds.dtype}, expected {dtype}")
    if len(ds.shape) != len(shape) or any(s is not None and s != d for s, d in zip(shape, ds.shape)):
        want = "[" + ", ".join("*" if s is None else str(s) for s in shape) + "]"
        raise DatasetFormatError(f"{path}: dataset {name} has shape {list(ds.shape)}, expected {want}")
    return ds


def _radar_attr(path: Path, f: h5py.File, name: str) -> float:
    if "radar" not in f or name not in f["radar"].attrs:
        raise DatasetFormatError(f"{path}: required attribute /radar {name} is missing")
    v = _attr_to_python(f["radar"].attrs[name])
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise DatasetFormatError(f"{path}: attribute /radar {name} must be a finite number, got {v!r}")
    return float(v)


class _Layout:
    """Validated header of an open dataset: radar metadata, the per-scan datasets and the complete row count."""

    def __init__(self, path: Path, f: h5py.File, *, with_raw: bool) -> None:
        _check_format(path, f)
        self.path = path
        self.channels = _dataset(path, f, "/radar/channels", np.dtype(np.int16), (None, 2))[()]
        self.tx_offset_body = _dataset(path, f, "/radar/tx_offset_body", np.dtype(np.float64), (None, 3))[()]
        self.rx_offset_body = _dataset(path, f, "/radar/rx_offset_body", np.dtype(np.float64), (None, 3))[()]
        n_tx, n_rx = len(self.tx_offset_body), len(self.rx_offset_body)
        if len(self.channels) and (self.channels.min() < 0 or self.channels[:, 0].max() >= n_tx
                                   or self.channels[:, 1].max() >= n_rx):
            raise DatasetFormatError(f"{path}: /radar/channels refers to tx/rx ids outside /radar/tx_offset_body "
                                     f"[{n_tx}] or /radar/rx_offset_body [{n_rx}]")
        self.radar = {k: _radar_attr(path, f, k) for k in ("dt", "t0", "f_min", "f_max")}
        self.ds: dict[str, h5py.Dataset] = {}
        ns = f["/scans/samples"].shape[1] if "/scans/samples" in f and f["/scans/samples"].ndim == 2 else None
        names = list(_REQUIRED_SCAN_FIELDS) + [k for k in OPTIONAL_SCAN_FIELDS if f"/scans/{k}" in f]
        self.has_raw = "/scans/raw_samples" in f
        if self.has_raw:
            names.append("raw_samples")
        lengths: dict[str, int] = {}
        for name in names:
            dtype, tail = _SCAN_SPEC[name]
            tail = tuple(None if isinstance(s, str) else s for s in tail)
            ds = _dataset(path, f, f"/scans/{name}", dtype, (None, *tail))
            if name == "samples" and ns == 0:
                raise DatasetFormatError(f"{path}: dataset /scans/samples has no samples per scan")
            lengths[name] = int(ds.shape[0])
            self.ds[name] = ds
        self.raw_dt = self.mseq_code = None
        if self.has_raw:
            self.raw_dt = _radar_attr(path, f, "raw_dt")
            self.mseq_code = _dataset(path, f, "/radar/mseq_code", np.dtype(np.int8), (None,))[()]
        if not with_raw:
            self.ds.pop("raw_samples", None)
        self.writer_open = bool(_attr_to_python(f.attrs.get("writer_open", 0)))
        has_counter = "n_scans_complete" in f.attrs
        # a writer that is running (or was killed) may have resized some datasets of the next chunk only
        if len(set(lengths.values())) > 1 and not (self.writer_open and has_counter):
            other = next(k for k in names if lengths[k] != lengths["samples"])
            raise DatasetFormatError(f"{path}: dataset /scans/{other} has {lengths[other]} rows but "
                                     f"/scans/samples has {lengths['samples']} (length mismatch)")
        self.n_rows = max(lengths.values())
        nc = _attr_to_python(f.attrs["n_scans_complete"]) if has_counter else self.n_rows
        shortest = min(lengths, key=lengths.get)
        if self.writer_open and isinstance(nc, int) and not isinstance(nc, bool) and nc > lengths[shortest]:
            # a live file read while its writer appends: the counter can be seen before the new extents (HDF5
            # metadata reaches a reader in pieces); every visible row is below the counter, so it is complete
            nc = lengths[shortest]
        if isinstance(nc, bool) or not isinstance(nc, int) or nc < 0 or nc > lengths[shortest]:
            raise DatasetFormatError(f"{path}: root attribute n_scans_complete = {nc!r} is not in [0, "
                                     f"{lengths[shortest]}] (rows in /scans/{shortest})")
        self.n_complete = nc
        self.attrs = {k: _attr_to_python(v) for k, v in f.attrs.items() if k not in _RESERVED_ROOT_ATTRS}

    def records(self, start: int, stop: int, truth: dict[str, Any] | None) -> ScanRecords:
        arrays = {k: ds[start:stop] for k, ds in self.ds.items()}
        arrays = {k: v.astype(_SCAN_SPEC[k][0], copy=False) for k, v in arrays.items()}
        ch = arrays["channel"]
        if len(ch) and (ch.min() < 0 or ch.max() >= len(self.channels)):
            raise DatasetFormatError(f"{self.path}: /scans/channel holds values outside [0, "
                                     f"{len(self.channels)}) (rows of /radar/channels)")
        return ScanRecords(
            channels=self.channels.astype(np.int16, copy=False),
            tx_offset_body=self.tx_offset_body.astype(np.float64, copy=False),
            rx_offset_body=self.rx_offset_body.astype(np.float64, copy=False),
            dt=self.radar["dt"], t0=self.radar["t0"], f_min=self.radar["f_min"], f_max=self.radar["f_max"],
            raw_dt=self.raw_dt if "raw_samples" in arrays else None,
            mseq_code=self.mseq_code.astype(np.int8, copy=False) if "raw_samples" in arrays else None,
            attrs=dict(self.attrs), truth=truth, **arrays,
        )


def _read_truth(path: Path, f: h5py.File, n: int, truncated: bool) -> dict[str, Any] | None:
    if "truth" not in f:
        return None
    g = f["truth"]
    truth: dict[str, Any] = {}
    for k in ("tx_pos", "rx_pos"):
        if k in g:
            a = _dataset(path, f, f"/truth/{k}", np.dtype(np.float64), (None, 3))[()]
            if len(a) < n or (len(a) != n and not truncated):
                raise DatasetFormatError(f"{path}: dataset /truth/{k} has {len(a)} rows but /scans has {n} "
                                         f"(length mismatch)")
            truth[k] = a[:n].astype(np.float64, copy=False)
    if "targets" in g:
        table = {k: ds[()] for k, ds in g["targets"].items()}
        for k in TARGET_STR_COLUMNS:
            if k in table:
                table[k] = np.array([v.decode() if isinstance(v, bytes) else str(v) for v in table[k]], dtype=object)
        truth["targets"] = targets_from_table(table)
    if "scene" in g.attrs:
        truth["scene"] = scene_from_json(_attr_to_python(g.attrs["scene"]))
    if "flight" in g:
        truth["flight"] = {k: ds[()] for k, ds in g["flight"].items()}
    return truth


def read_dataset(path: str | Path, *, with_truth: bool = True, with_raw: bool = True) -> ScanRecords:
    """Read and validate a gprsar dataset; rows beyond n_scans_complete are dropped with a warning."""
    path = Path(path)
    with _open_for_read(path) as f:
        layout = _Layout(path, f, with_raw=with_raw)
        n = layout.n_complete
        truncated = n < layout.n_rows or layout.writer_open
        if n < layout.n_rows:
            warnings.warn(f"{path}: {layout.n_rows - n} row(s) beyond n_scans_complete = {n} were ignored "
                          f"(the writer stopped mid-chunk)", IncompleteDatasetWarning, stacklevel=2)
        truth = _read_truth(path, f, n, truncated) if with_truth else None
        return layout.records(0, n, truth)


def read_truth(path: str | Path) -> dict[str, Any] | None:
    """The dataset's /truth (targets, scene, flight, true positions of the complete rows) without the A-scans."""
    path = Path(path)
    with _open_for_read(path) as f:
        layout = _Layout(path, f, with_raw=False)
        n = layout.n_complete
        return _read_truth(path, f, n, n < layout.n_rows or layout.writer_open)


@dataclasses.dataclass(frozen=True)
class ScanPositions:
    """The antenna positions and bookkeeping of a dataset's complete rows, without the A-scans (local ENU, m)."""

    tx_pos: np.ndarray  # [N, 3] m
    rx_pos: np.ndarray  # [N, 3] m
    flags: np.ndarray  # [N] uint8 flag bits (gprsar.io.flags)
    channel: np.ndarray  # [N] row of the channel table
    sweep: np.ndarray | None  # [N] sweep index, when the dataset has one
    attrs: dict[str, Any]  # root attributes (provenance, e.g. `area`)


def read_scan_positions(path: str | Path) -> ScanPositions:
    """Positions, flags, channel and sweep of a dataset's complete rows, validated like read_dataset, no samples."""
    path = Path(path)
    with _open_for_read(path) as f:
        layout = _Layout(path, f, with_raw=False)
        n = layout.n_complete
        arrays = {k: layout.ds[k][:n].astype(_SCAN_SPEC[k][0], copy=False)
                  for k in ("tx_pos", "rx_pos", "flags", "channel", "sweep") if k in layout.ds}
        return ScanPositions(sweep=arrays.pop("sweep", None), attrs=dict(layout.attrs), **arrays)


class DatasetReader:
    """Follows a dataset that may still be written (SWMR reader): each `poll` returns the new complete rows."""

    def __init__(self, path: str | Path, start_row: int = 0, *, with_raw: bool = False) -> None:
        """Start reading at row `start_row` (0-based); nothing is opened until the first poll."""
        if int(start_row) != start_row or start_row < 0:
            raise ValueError(f"start_row must be a non-negative integer, got {start_row}")
        self.path = Path(path)
        self.next_row = int(start_row)
        self.with_raw = with_raw
        self.writer_open = True  # until a poll has seen the file closed

    def poll(self) -> ScanRecords | None:
        """Re-open the file and return the complete rows not yet returned (None if none are new)."""
        with _open_for_read(self.path) as f:
            layout = _Layout(self.path, f, with_raw=self.with_raw)
            self.writer_open = layout.writer_open
            if self.next_row > layout.n_complete:
                raise ValueError(f"{self.path}: start row {self.next_row} is beyond the {layout.n_complete} "
                                 f"complete rows")
            if layout.n_complete == self.next_row:
                return None
            rec = layout.records(self.next_row, layout.n_complete, None)
        self.next_row += rec.n_scans
        return rec


def iter_chunks(path: str | Path, start_row: int = 0, *, poll_s: float = 0.2, idle_timeout_s: float | None = 30.0,
                with_raw: bool = False) -> Iterator[ScanRecords]:
    """Yield new complete rows of a dataset being written until its writer closes it.

    Polls every `poll_s` seconds; raises TimeoutError after `idle_timeout_s` seconds without new rows while the
    writer still holds the file (None waits forever). A file that cannot be opened yet (being created) is retried.
    """
    reader = DatasetReader(path, start_row, with_raw=with_raw)
    last_new = _time.monotonic()
    opened = False
    while True:
        try:
            rec = reader.poll()
            opened = True
        except (FileNotFoundError, DatasetOpenError):
            if opened or (idle_timeout_s is not None and _time.monotonic() - last_new > idle_timeout_s):
                raise
            _time.sleep(poll_s)  # the writer has not created the file (or its layout) yet
            continue
        if rec is not None:
            last_new = _time.monotonic()
            yield rec
            continue
        if not reader.writer_open:
            return
        if idle_timeout_s is not None and _time.monotonic() - last_new > idle_timeout_s:
            raise TimeoutError(f"{path}: no new rows for {idle_timeout_s} s while the writer holds the file "
                               f"(writer stalled or killed); {reader.next_row} rows read")
        _time.sleep(poll_s)
