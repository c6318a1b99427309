"""Read and write the gprsar HDF5 dataset (format "gprsar-dataset", version 1; layout in gprsar/DATASET.md).

The dataset is the one boundary between how the data was made (simulation, bench, another tool) and the
processing chain. `DatasetWriter` appends chunks of A-scans to resizable datasets in SWMR mode and updates the
root attribute `n_scans_complete` after each flushed chunk, so a file whose writer was killed still reads back
every chunk reported complete. Every dataset the writer makes carries a Fletcher-32 checksum per HDF5 chunk.
`read_dataset` validates the layout and returns `ScanRecords`; `DatasetReader` / `iter_chunks` follow a file that
is still being written (live / HIL mode). Damage is reported, never imaged: a truncated file is read as far as its
complete chunks go or refused (`DatasetTruncatedError`), corrupt metadata is refused (`DatasetDamagedError`), and
the rows of a chunk that fails its checksum are flagged or left out (`DamagedDatasetWarning`).
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import functools
import itertools
import json
import logging
import math
import time as _time
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from gprsar.io.flags import CORRUPT_FRAME
from gprsar.io.records import ScanRecords
from gprsar.scene import Clutter, Scene, SoilLayer, Surface, Target, Terrain

logger = logging.getLogger(__name__)

FORMAT_NAME = "gprsar-dataset"
FORMAT_VERSION = 1  # newest version this module reads and the version it writes
LIBVER = ("v110", "v110")  # HDF5 >= 1.10 can read the files; v110 is the lowest bound that supports SWMR

OPTIONAL_SCAN_FIELDS = ("attitude", "height_agl", "sweep", "direction")
PAYLOAD_FIELDS = ("samples", "raw_samples")  # a corrupt chunk of these is flagged CORRUPT_FRAME and set to NaN
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
# HDF5's SWMR reader retries a metadata block whose checksum fails 100 times, doubling a 1 ns sleep each time
# (2**99 ns in all: it never returns on a damaged or truncated file); 28 tries sleep 2**27 ns = 0.13 s in all
# (a failed block costs ~0.3 s, measured), still far longer than the torn read of a block the writer is
# rewriting, which is what the retries are for
SWMR_METADATA_READ_ATTEMPTS = 28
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
TARGET_STR_COLUMNS = ("label", "id", "shape", "material", "interior")  # interior: JSON [[thickness m, eps_r], ...]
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


class DatasetDamagedError(DatasetFormatError):
    """The file is damaged: its HDF5 metadata fails its checksums (or cannot be decoded); nothing is read."""


class DatasetTruncatedError(DatasetDamagedError):
    """The file is shorter than its HDF5 superblock says (a copy cut short, a full disk); what is left is unusable."""


class IncompleteDatasetWarning(UserWarning):
    """The file holds rows beyond `n_scans_complete` (writer killed mid-chunk); they were ignored."""


class DamagedDatasetWarning(UserWarning):
    """Rows of a damaged file were flagged or left out: chunks failed their checksum, or lie beyond a truncation.

    `damage` lists (dataset, first row, end row, what was done) for each bad chunk, rows 0-based in the file.
    """

    def __init__(self, message: str, damage: Sequence[tuple[str, int, int, str]] = ()) -> None:
        """Warning `message`; `damage` as in the class docstring."""
        super().__init__(message)
        self.damage = list(damage)


# ----------------------------------------------------------------------------------------------------------
# truth helpers: Targets and Scene <-> HDF5 form
# ----------------------------------------------------------------------------------------------------------

def targets_to_table(targets: Sequence[Target]) -> dict[str, np.ndarray]:
    """Column table of targets (str columns as object arrays, float columns float64; sizes in m, angles deg)."""
    table: dict[str, np.ndarray] = {}
    for name in TARGET_STR_COLUMNS:
        table[name] = np.array([json.dumps([list(layer) for layer in t.interior]) if name == "interior"
                                else str(getattr(t, name)) for t in targets], dtype=object)
    for name in TARGET_FLOAT_COLUMNS:
        table[name] = np.array([float(getattr(t, name)) for t in targets], dtype=np.float64)
    return table


def _interior(layers: Sequence[Sequence[float]]) -> tuple[tuple[float, float], ...]:
    """Target.interior from its JSON form, [[thickness m, eps_r], ...]."""
    return tuple((float(h), float(e)) for h, e in layers)


def _interior_from_text(text: str) -> tuple[tuple[float, float], ...]:
    """A target's layered interior from its /truth/targets JSON text; DatasetFormatError if it is not one."""
    try:
        return _interior(json.loads(text) if text else [])
    except (ValueError, TypeError) as exc:
        raise DatasetFormatError(f"/truth/targets interior is not a list of [thickness, eps_r]: {text!r}") from exc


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
                v = v.decode() if isinstance(v, bytes) else str(v)
                kw[name] = _interior_from_text(v) if name == "interior" else v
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
            targets=tuple(Target(**(dict(t) | {"interior": _interior(t.get("interior", ()))}))
                          for t in d.get("targets", [])),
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


def _create_checked(group: h5py.Group, name: str, data: np.ndarray) -> h5py.Dataset:
    """A numeric dataset holding `data`, chunked with a Fletcher-32 checksum on each chunk."""
    return group.create_dataset(name, data=np.asarray(data), chunks=True, fletcher32=True)


def _write_radar_group(f: h5py.File, *, dt: float, t0: float, f_min: float, f_max: float, channels: np.ndarray,
                       tx_offset_body: np.ndarray, rx_offset_body: np.ndarray, raw_dt: float | None,
                       mseq_code: np.ndarray | None) -> None:
    """/radar: sampling attributes [s, Hz], channel table, antenna offsets [m, body FLU], M-sequence code."""
    radar = f.create_group("radar")
    for k, v in (("dt", dt), ("t0", t0), ("f_min", f_min), ("f_max", f_max)):
        radar.attrs[k] = float(v)
    _create_checked(radar, "channels", channels)
    _create_checked(radar, "tx_offset_body", tx_offset_body).attrs["units"] = "m"
    _create_checked(radar, "rx_offset_body", rx_offset_body).attrs["units"] = "m"
    if raw_dt is not None:
        radar.attrs["raw_dt"] = float(raw_dt)
        _create_checked(radar, "mseq_code", mseq_code)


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
        """Empty resizable /scans datasets (`chunk_rows` rows per HDF5 chunk, Fletcher-32 on each) with units."""
        scans = f.create_group("scans")
        out = {}
        for name in self._fields:
            dtype, tail = self._tail(name)
            ds = scans.create_dataset(name, shape=(0, *tail), maxshape=(None, *tail), dtype=dtype,
                                      chunks=(chunk_rows, *tail), compression=compression, fletcher32=True)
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
                _create_checked(g, k, truth[k]).attrs["units"] = "m"
        if "targets" in truth:
            tg = g.create_group("targets")
            for name, col in targets_to_table(truth["targets"]).items():
                if name in TARGET_STR_COLUMNS:  # fixed-length UTF-8: a chunk with a checksum (vlen cannot have one)
                    data = [str(v).encode("utf-8") for v in col]
                    dtype = h5py.string_dtype("utf-8", max([len(v) for v in data] + [1]))
                    tg.create_dataset(name, data=np.array(data, dtype=dtype), chunks=True, fletcher32=True)
                else:
                    _create_checked(tg, name, col).attrs["units"] = _TARGET_UNITS[name]
        if "scene" in truth:
            # fixed-length UTF-8: stored in the checksummed object header (a vlen string lives in the global heap,
            # which has no checksum, and the scene can give the chain its soil permittivity)
            text = scene_to_json(truth["scene"]).encode("utf-8")
            g.attrs.create("scene", text, dtype=h5py.string_dtype("utf-8", max(len(text), 1)))
        if "flight" in truth:
            fg = g.create_group("flight")
            for k, v in truth["flight"].items():
                _create_checked(fg, k, v)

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
# reader: opening a file (superblock checked first; SWMR reading with bounded metadata retries)
# ----------------------------------------------------------------------------------------------------------

_M32 = 0xFFFFFFFF


def _rot32(x: int, k: int) -> int:
    """x rotated left by k bits (32-bit)."""
    return ((x << k) | (x >> (32 - k))) & _M32


def _lookup3(data: bytes, initval: int = 0) -> int:
    """Bob Jenkins' lookup3 `hashlittle` of `data`: the checksum HDF5 stores after its v2/v3 superblock."""
    n = len(data)
    a = b = c = (0xDEADBEEF + n + initval) & _M32
    i = 0
    while n > 12:
        a = (a + int.from_bytes(data[i:i + 4], "little")) & _M32
        b = (b + int.from_bytes(data[i + 4:i + 8], "little")) & _M32
        c = (c + int.from_bytes(data[i + 8:i + 12], "little")) & _M32
        a = ((a - c) & _M32) ^ _rot32(c, 4)
        c = (c + b) & _M32
        b = ((b - a) & _M32) ^ _rot32(a, 6)
        a = (a + c) & _M32
        c = ((c - b) & _M32) ^ _rot32(b, 8)
        b = (b + a) & _M32
        a = ((a - c) & _M32) ^ _rot32(c, 16)
        c = (c + b) & _M32
        b = ((b - a) & _M32) ^ _rot32(a, 19)
        a = (a + c) & _M32
        c = ((c - b) & _M32) ^ _rot32(b, 4)
        b = (b + a) & _M32
        n -= 12
        i += 12
    if n == 0:
        return c
    tail = data[i:i + n] + bytes(12 - n)
    a = (a + int.from_bytes(tail[0:4], "little")) & _M32
    b = (b + int.from_bytes(tail[4:8], "little")) & _M32
    c = (c + int.from_bytes(tail[8:12], "little")) & _M32
    c = ((c ^ b) - _rot32(b, 14)) & _M32
    a = ((a ^ c) - _rot32(c, 11)) & _M32
    b = ((b ^ a) - _rot32(a, 25)) & _M32
    c = ((c ^ b) - _rot32(b, 16)) & _M32
    a = ((a ^ c) - _rot32(c, 4)) & _M32
    b = ((b ^ a) - _rot32(a, 14)) & _M32
    return ((c ^ b) - _rot32(b, 24)) & _M32


@dataclasses.dataclass(frozen=True)
class _FileState:
    """What a file's HDF5 superblock says, read before HDF5 opens it (sizes in bytes)."""

    size: int  # bytes on disk when checked
    eof: int  # end-of-file address the superblock records: the file holds at least this many bytes
    version: int  # superblock version
    writer_flags: int  # file consistency flags: bit 0 open for writing, bit 2 open for SWMR writing

    @property
    def truncated(self) -> bool:
        """True when the file is shorter than its superblock records (cut short)."""
        return self.size < self.eof


def _read_superblock(path: Path) -> _FileState:
    """The superblock facts of `path` (signature at 0, 512, 1024, ...); DatasetFormatError subclasses otherwise."""
    size = path.stat().st_size
    head = b""
    where = 0
    with path.open("rb") as fh:
        while where + len(HDF5_SIGNATURE) <= size:
            fh.seek(where)
            head = fh.read(96)
            if head.startswith(HDF5_SIGNATURE):
                break
            where = 512 if where == 0 else 2 * where
        else:
            hint = f"; it holds only {size} bytes: empty or cut short?" if size < 512 else ""
            raise DatasetOpenError(f"{path} is not a gprsar dataset (not an HDF5 file{hint})")
    version = head[8] if len(head) > 8 else -1
    if version in (0, 1):
        so = head[13] if len(head) > 13 else 8
        at = 24 if version == 0 else 28  # base address, free-space address, end-of-file address, driver block
        end, flags = at + 4 * so, int.from_bytes(head[20:24], "little")
    elif version in (2, 3):
        so = head[9] if len(head) > 9 else 8
        at = 12  # base address, superblock extension, end-of-file address, root object header, checksum
        end, flags = at + 4 * so + 4, head[11] if len(head) > 11 else 0
    elif version < 0:
        end, so, at, flags = 96, 8, 0, 0
    else:
        raise DatasetDamagedError(f"{path} is damaged: HDF5 superblock version {version} is unknown (corrupt "
                                  f"bytes at offset {where + 8}, or a newer HDF5 format)")
    if so not in (2, 4, 8):
        raise DatasetDamagedError(f"{path} is damaged: its HDF5 superblock gives {so}-byte addresses")
    if len(head) < end:
        raise DatasetTruncatedError(f"{path} is truncated: its {size} bytes end inside the HDF5 superblock (a copy "
                                    f"cut short or a disk that filled up while writing)")
    if version >= 2 and _lookup3(head[:end - 4]) != int.from_bytes(head[end - 4:end], "little"):
        raise DatasetDamagedError(f"{path} is damaged: its HDF5 superblock (bytes {where}-{where + end - 1}) fails "
                                  f"its checksum")
    eof = int.from_bytes(head[at + 2 * so:at + 3 * so], "little")
    return _FileState(size=size, eof=eof, version=version, writer_flags=flags)


def _superblock(path: Path) -> _FileState:
    """`_read_superblock`, re-read twice over 0.1 s if it looks damaged or truncated (a writer may be mid-flush)."""
    for attempt in range(3):
        try:
            state = _read_superblock(path)
        except DatasetDamagedError:
            if attempt == 2:
                raise
        else:
            if attempt == 2 or not (state.truncated and state.writer_flags):
                return state
        _time.sleep(0.05)
    raise AssertionError("unreachable")


@functools.lru_cache(maxsize=1)
def _read_attempts_setter() -> Callable[[int, int], int] | None:
    """HDF5's H5Pset_metadata_read_attempts from the library h5py links (h5py does not wrap it), or None."""
    try:
        fn = ctypes.CDLL(h5py.h5p.__file__).H5Pset_metadata_read_attempts
    except (OSError, AttributeError) as exc:
        logger.warning("cannot bound HDF5's SWMR metadata read retries (%s): reading a damaged file that a writer "
                       "holds or held may take very long", exc)
        return None
    fn.argtypes = [ctypes.c_int64, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


def _open_swmr(path: Path) -> h5py.File:
    """Open `path` as a SWMR reader that reads a bad metadata block at most SWMR_METADATA_READ_ATTEMPTS times."""
    fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    fapl.set_fclose_degree(h5py.h5f.CLOSE_STRONG)  # as h5py.File's own access list: closing closes everything
    setter = _read_attempts_setter()
    if setter is not None:
        with h5py._objects.phil:  # h5py's lock around every HDF5 call
            if setter(fapl.id, SWMR_METADATA_READ_ATTEMPTS) < 0:
                raise OSError("H5Pset_metadata_read_attempts failed")
    fid = h5py.h5f.open(str(path).encode(), h5py.h5f.ACC_RDONLY | h5py.h5f.ACC_SWMR_READ, fapl=fapl)
    return h5py.File(fid)


def _reason(exc: BaseException) -> str:
    """First line of an (HDF5) exception's message."""
    text = str(exc.args[0]) if exc.args else type(exc).__name__
    return text.strip().splitlines()[0] if text.strip() else type(exc).__name__


def _truncation(path: Path, state: _FileState, detail: str) -> str:
    """Message for a truncated file: bytes on disk against the end of file its superblock records, then `detail`."""
    return (f"{path} is truncated: {state.size} of the {state.eof} bytes its HDF5 superblock records are on disk "
            f"({state.eof - state.size} missing: a copy cut short, or a disk that filled up while writing); {detail}")


def _unreadable(path: Path, exc: OSError) -> DatasetOpenError | DatasetDamagedError:
    """The error for a file HDF5 will not open: damaged when its metadata checksums fail, else not openable."""
    if "checksum" in str(exc):
        return DatasetDamagedError(f"{path} is damaged: HDF5 cannot open it ({_reason(exc)})")
    return DatasetOpenError(f"{path}: cannot open the HDF5 file ({_reason(exc)})")


def _open_for_read(path: Path) -> tuple[h5py.File, _FileState]:
    """Open a gprsar dataset read-only: plain, or as a SWMR reader while a writer holds (or held) it.

    A truncated file is opened as a SWMR reader too (HDF5 refuses a short file otherwise); the caller reads only
    what lies inside it, and DatasetTruncatedError is raised where that is not enough.
    """
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    state = _superblock(path)
    if state.truncated:
        if _read_attempts_setter() is None:
            raise DatasetTruncatedError(_truncation(path, state, "not read (HDF5's retries cannot be bounded here)"))
        try:
            return _open_swmr(path), state
        except OSError as exc:
            raise DatasetTruncatedError(_truncation(path, state, f"HDF5 cannot open what is left "
                                                                 f"({_reason(exc)})")) from exc
    try:
        return h5py.File(path, "r"), state
    except OSError as plain_exc:
        if not state.writer_flags:
            raise _unreadable(path, plain_exc) from plain_exc
        try:
            return _open_swmr(path), state
        except OSError as swmr_exc:
            if "checksum" in str(swmr_exc):
                raise _unreadable(path, swmr_exc) from swmr_exc
            raise DatasetOpenError(f"{path}: cannot open the HDF5 file ({_reason(plain_exc)}; as SWMR reader: "
                                   f"{_reason(swmr_exc)})") from swmr_exc


@contextlib.contextmanager
def _reading(path: Path, state: _FileState, what: str) -> Iterator[None]:
    """Report an HDF5 failure while reading `what` as damage: DatasetTruncatedError or DatasetDamagedError."""
    try:
        yield
    except DatasetFormatError:
        raise
    except (OSError, KeyError, RuntimeError, UnicodeDecodeError) as exc:
        if state.truncated:
            raise DatasetTruncatedError(_truncation(path, state, f"{what} is not in the part that is left "
                                                                 f"({_reason(exc)})")) from exc
        raise DatasetDamagedError(f"{path} is damaged: HDF5 cannot read {what} ({_reason(exc)})") from exc


# ----------------------------------------------------------------------------------------------------------
# reader: layout validation and rows
# ----------------------------------------------------------------------------------------------------------

def _root_attr(f: h5py.File, name: str, default: Any = None) -> Any:
    """Root attribute `name` as a Python value, `default` if absent (HDF5 errors propagate: h5py's get hides them)."""
    return _attr_to_python(f.attrs[name]) if name in f.attrs else default


def _check_format(path: Path, f: h5py.File) -> None:
    fmt = _root_attr(f, "format")
    if fmt is None:
        raise DatasetFormatError(f"{path} is not a gprsar dataset (root attribute 'format' is missing)")
    if fmt != FORMAT_NAME:
        raise DatasetFormatError(f"{path} is not a gprsar dataset (root attribute 'format' is {fmt!r}, "
                                 f"expected {FORMAT_NAME!r})")
    version = _root_attr(f, "version")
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


def _rows_on_disk(ds: h5py.Dataset, n: int, size: int) -> int:
    """How many of the first `n` rows of `ds` have all their data within the first `size` bytes of the file."""
    if n == 0 or ds.size == 0 or ds.id.get_create_plist().get_layout() == h5py.h5d.COMPACT:
        return n  # nothing stored, or stored in the object header (already read)
    if ds.chunks is None:
        offset = ds.id.get_offset()
        return n if offset is not None and offset + ds.id.get_storage_size() <= size else 0
    steps = [range(0, n, ds.chunks[0])] + [range(0, d, c) for d, c in zip(ds.shape[1:], ds.chunks[1:])]
    for coord in itertools.product(*steps):  # row-major: the first row block with a chunk missing ends the rows
        info = ds.id.get_chunk_info_by_coord(coord)
        if info.byte_offset is None or info.byte_offset + info.size > size:
            return int(coord[0])
    return n


def _read_rows(ds: h5py.Dataset, start: int, stop: int, dtype: np.dtype,
               retries: int) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """Rows [start, stop) of `ds` as `dtype`, and the row ranges whose chunk fails to read back.

    One read first; if it fails, chunk by chunk to find the bad chunks. A chunk fails when its data no longer
    match their Fletcher-32 checksum (or no longer decompress); it is read `retries` more times 20 ms apart first
    (a live writer may be rewriting a partly filled chunk). An error that is not the chunk's data (its index is
    unreadable) propagates.
    """
    out = np.empty((max(stop - start, 0), *ds.shape[1:]), dtype=dtype)
    if stop <= start:
        return out, []
    try:
        ds.read_direct(out, np.s_[start:stop], np.s_[0:stop - start])
        return out, []
    except OSError:
        if ds.chunks is None:
            raise
    bad: list[tuple[int, int]] = []
    step = ds.chunks[0]
    a = start
    while a < stop:
        b = min(stop, (a // step + 1) * step)
        for attempt in range(retries + 1):
            try:
                ds.read_direct(out, np.s_[a:b], np.s_[a - start:b - start])
                break
            except OSError:
                if attempt == 0:  # raises unless the chunk's stored bytes read (its index is sound): bad data
                    ds.id.read_direct_chunk((a // step * step,) + (0,) * (ds.ndim - 1))
                if attempt == retries:
                    out[a - start:b - start] = 0
                    bad.append((a, b))
                else:
                    _time.sleep(0.02)
        a = b
    return out, bad


def _row_ranges(ranges: Sequence[tuple[int, int]]) -> str:
    """Row ranges [a, b) as text 'a-(b-1), ...' (0-based file rows)."""
    return ", ".join(f"{a}-{b - 1}" if b - a > 1 else str(a) for a, b in ranges)


def _damage_message(path: Path, damage: Sequence[tuple[str, int, int, str]]) -> str:
    """One warning text naming every bad chunk (dataset, rows) and what was done with its rows."""
    by: dict[tuple[str, str], list[tuple[int, int]]] = {}
    for name, a, b, action in damage:
        by.setdefault((name, action), []).append((a, b))
    parts = [f"/scans/{name} rows {_row_ranges(r)} ({action})" for (name, action), r in by.items()]
    return (f"{path}: {len(damage)} chunk(s) failed their checksum (corrupt bytes), not imaged: " + "; ".join(parts))


class _Layout:
    """Validated header of an open dataset: radar metadata, the per-scan datasets and the complete row count."""

    def __init__(self, path: Path, f: h5py.File, state: _FileState, *, with_raw: bool) -> None:
        self.path = path
        self.state = state
        with _reading(path, state, "its layout (root attributes, /radar, /scans)"):
            self._read_header(f, with_raw)
        self.n_counted = self.n_complete  # the completion counter (all rows for files from other tools)
        self.n_lost = 0  # complete rows left out because their data lie beyond a truncation
        if state.truncated:
            with _reading(path, state, "the chunk index of /scans"):
                on_disk = min((_rows_on_disk(ds, self.n_complete, state.size) for ds in self.ds.values()),
                              default=self.n_complete)
            self.n_lost = self.n_complete - on_disk
            self.n_complete = on_disk

    def _table(self, f: h5py.File, name: str, dtype: np.dtype, shape: tuple[Any, ...]) -> np.ndarray:
        """A whole /radar table, checked against dtype and shape (and, in a truncated file, against the cut)."""
        ds = _dataset(self.path, f, name, dtype, shape)
        with _reading(self.path, self.state, name):
            if self.state.truncated and _rows_on_disk(ds, len(ds), self.state.size) < len(ds):
                raise DatasetTruncatedError(_truncation(self.path, self.state, f"{name} lies beyond the cut"))
            return ds[()]

    def _read_header(self, f: h5py.File, with_raw: bool) -> None:
        """Check format and version, read /radar, open and check the /scans datasets and the row counter."""
        path = self.path
        _check_format(path, f)
        self.channels = self._table(f, "/radar/channels", np.dtype(np.int16), (None, 2))
        self.tx_offset_body = self._table(f, "/radar/tx_offset_body", np.dtype(np.float64), (None, 3))
        self.rx_offset_body = self._table(f, "/radar/rx_offset_body", np.dtype(np.float64), (None, 3))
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
            self.mseq_code = self._table(f, "/radar/mseq_code", np.dtype(np.int8), (None,))
        if not with_raw:
            self.ds.pop("raw_samples", None)
        self.writer_open = bool(_root_attr(f, "writer_open", 0))
        has_counter = "n_scans_complete" in f.attrs
        if len(set(lengths.values())) > 1 and not self.writer_open and f.swmr_mode:
            # a SWMR reader refreshes each dataset's extent on its own: one seen before the writer's last
            # append and another after it differ although the closed file agrees; look again before judging
            for _ in range(3):
                for name in lengths:
                    ds = f[f"/scans/{name}"]
                    ds.refresh()
                    lengths[name] = int(ds.shape[0])
                if len(set(lengths.values())) == 1:
                    break
                _time.sleep(0.02)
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

    def read(self, names: Sequence[str], start: int,
             stop: int) -> tuple[dict[str, np.ndarray], np.ndarray, list[tuple[str, int, int, str]]]:
        """Rows [start, stop) of the /scans datasets `names`, the mask of rows kept, and the damage found.

        Rows of a corrupt chunk of a payload dataset (samples, raw_samples) are kept with CORRUPT_FRAME set in
        `flags` (when read) and the payload NaN; rows of a corrupt chunk of any other dataset are left out.
        """
        retries = 3 if self.state.writer_flags else 0
        arrays: dict[str, np.ndarray] = {}
        bad: dict[str, list[tuple[int, int]]] = {}
        for k in names:
            with _reading(self.path, self.state, f"/scans/{k} rows {start}-{stop - 1}"):
                arrays[k], bad[k] = _read_rows(self.ds[k], start, stop, _SCAN_SPEC[k][0], retries)
        keep = np.ones(max(stop - start, 0), bool)
        damage: list[tuple[str, int, int, str]] = []
        for k, ranges in bad.items():
            for a, b in ranges:
                rows = slice(a - start, b - start)
                if k in PAYLOAD_FIELDS:
                    arrays[k][rows] = np.nan
                    if "flags" in arrays:
                        arrays["flags"][rows] |= np.uint8(CORRUPT_FRAME)
                    damage.append((k, a, b, "rows kept, flagged CORRUPT_FRAME, samples NaN"))
                else:
                    keep[rows] = False
                    damage.append((k, a, b, "rows left out"))
        if not keep.all():
            arrays = {k: v[keep] for k, v in arrays.items()}
        return arrays, keep, damage

    def records(self, start: int, stop: int,
                truth: dict[str, Any] | None) -> tuple[ScanRecords, list[tuple[str, int, int, str]]]:
        """Rows [start, stop) as ScanRecords (truth positions are rows [start, stop) too) and the damage found."""
        arrays, keep, damage = self.read(list(self.ds), start, stop)
        if truth is not None and not keep.all():
            truth = {k: (v[keep] if k in ("tx_pos", "rx_pos") else v) for k, v in truth.items()}
        return self.scan_records(arrays, truth), damage

    def scan_records(self, arrays: dict[str, np.ndarray], truth: dict[str, Any] | None) -> ScanRecords:
        """ScanRecords around per-scan arrays read from this file (the channel column checked)."""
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

    def warn(self, damage: Sequence[tuple[str, int, int, str]], stacklevel: int) -> None:
        """Warn (DamagedDatasetWarning) about a truncation and about corrupt chunks, if any."""
        if self.state.truncated:
            lost = (f"rows {self.n_complete}-{self.n_counted - 1} of the {self.n_counted} complete rows lie beyond "
                    f"the cut and were left out" if self.n_lost else f"all {self.n_counted} complete rows lie "
                    f"inside what is left")
            warnings.warn(DamagedDatasetWarning(_truncation(self.path, self.state, lost),
                                                [("*", self.n_complete, self.n_counted, "rows left out")]
                                                if self.n_lost else []), stacklevel=stacklevel + 1)
        if damage:
            warnings.warn(DamagedDatasetWarning(_damage_message(self.path, damage), damage),
                          stacklevel=stacklevel + 1)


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
        table = {k: _member(path, g["targets"], k)[()] for k in g["targets"]}
        for k in TARGET_STR_COLUMNS:
            if k in table:
                table[k] = np.array([v.decode() if isinstance(v, bytes) else str(v) for v in table[k]], dtype=object)
        truth["targets"] = targets_from_table(table)
    if "scene" in g.attrs:
        try:
            truth["scene"] = scene_from_json(_attr_to_python(g.attrs["scene"]))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise DatasetDamagedError(f"{path} is damaged: /truth attribute scene is not valid JSON ({exc})") from exc
    if "flight" in g:
        truth["flight"] = {k: _member(path, g["flight"], k)[()] for k in g["flight"]}
    return truth


def _member(path: Path, group: h5py.Group, name: str) -> h5py.Dataset:
    """Dataset `name` of `group` (KeyError/OSError from HDF5 if its header is unreadable; h5py's items() hides it)."""
    obj = group[name]
    if not isinstance(obj, h5py.Dataset):
        raise DatasetFormatError(f"{path}: {group.name}/{name} is not a dataset")
    return obj


def _truth_or_none(path: Path, f: h5py.File, state: _FileState, n: int, short: bool,
                   stacklevel: int) -> dict[str, Any] | None:
    """`_read_truth`, or None with a DamagedDatasetWarning when /truth is damaged or lies beyond a truncation."""
    try:
        with _reading(path, state, "/truth"):
            if state.truncated and "truth" in f:
                beyond: list[str] = []
                f["truth"].visititems(lambda name, obj: beyond.append(name) if isinstance(obj, h5py.Dataset)
                                      and _rows_on_disk(obj, len(obj) if obj.ndim else 1, state.size)
                                      < (len(obj) if obj.ndim else 1) else None)
                if beyond:
                    raise DatasetTruncatedError(_truncation(path, state, f"/truth/{beyond[0]} lies beyond the cut"))
            return _read_truth(path, f, n, short)
    except DatasetDamagedError as exc:
        warnings.warn(DamagedDatasetWarning(f"/truth left out (no scoring against it): {exc}"),
                      stacklevel=stacklevel + 1)
        return None


def read_dataset(path: str | Path, *, with_truth: bool = True, with_raw: bool = True) -> ScanRecords:
    """Read and validate a gprsar dataset; rows beyond n_scans_complete are dropped with a warning.

    Damage: a truncated file gives the rows inside it (DamagedDatasetWarning) or DatasetTruncatedError; corrupt
    metadata raises DatasetDamagedError; rows of chunks that fail their checksum are flagged or left out
    (DamagedDatasetWarning naming them); /truth that cannot be read intact is left out with a warning.
    """
    path = Path(path)
    f, state = _open_for_read(path)
    with f:
        layout = _Layout(path, f, state, with_raw=with_raw)
        n = layout.n_complete
        short = n < layout.n_rows or layout.writer_open or state.truncated
        if layout.n_counted < layout.n_rows:
            warnings.warn(f"{path}: {layout.n_rows - layout.n_counted} row(s) beyond n_scans_complete = "
                          f"{layout.n_counted} were ignored (the writer stopped mid-chunk)", IncompleteDatasetWarning,
                          stacklevel=2)
        truth = _truth_or_none(path, f, state, n, short, stacklevel=2) if with_truth else None
        rec, damage = layout.records(0, n, truth)
    layout.warn(damage, stacklevel=2)
    return rec


def read_truth(path: str | Path) -> dict[str, Any] | None:
    """The dataset's /truth (targets, scene, flight, true positions of the complete rows) without the A-scans."""
    path = Path(path)
    f, state = _open_for_read(path)
    with f:
        layout = _Layout(path, f, state, with_raw=False)
        n = layout.n_complete
        truth = _truth_or_none(path, f, state, n, n < layout.n_rows or layout.writer_open or state.truncated,
                               stacklevel=2)
    layout.warn([], stacklevel=2)
    return truth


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
    """Positions, flags, channel and sweep of a dataset's complete rows, validated like read_dataset, no samples.

    Rows of a chunk of these datasets that fails its checksum are left out (DamagedDatasetWarning); the samples
    are not read, so their damage is not seen here.
    """
    path = Path(path)
    f, state = _open_for_read(path)
    with f:
        layout = _Layout(path, f, state, with_raw=False)
        names = [k for k in ("tx_pos", "rx_pos", "flags", "channel", "sweep") if k in layout.ds]
        arrays, _, damage = layout.read(names, 0, layout.n_complete)
    layout.warn(damage, stacklevel=2)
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
        """Re-open the file and return the complete rows not yet returned (None if none are new).

        Damaged rows are flagged or left out as in read_dataset (DamagedDatasetWarning); a truncated file is read
        as far as it goes and counts as closed (nothing can be appended to it any more).
        """
        f, state = _open_for_read(self.path)
        with f:
            layout = _Layout(self.path, f, state, with_raw=self.with_raw)
            self.writer_open = layout.writer_open and not state.truncated
            if self.next_row > layout.n_complete:
                raise ValueError(f"{self.path}: start row {self.next_row} is beyond the {layout.n_complete} "
                                 f"complete rows")
            if layout.n_complete == self.next_row:
                return None
            rec, damage = layout.records(self.next_row, layout.n_complete, None)
        self.next_row = layout.n_complete
        layout.warn(damage, stacklevel=2)
        return rec if rec.n_scans else None


def iter_chunks(path: str | Path, start_row: int = 0, *, poll_s: float = 0.2, idle_timeout_s: float | None = 30.0,
                with_raw: bool = False) -> Iterator[ScanRecords]:
    """Yield new complete rows of a dataset being written until its writer closes it.

    Polls every `poll_s` seconds; raises TimeoutError after `idle_timeout_s` seconds without new rows while the
    writer still holds the file (None waits forever). A file that cannot be opened yet (being created) is retried;
    a damaged or truncated file raises at once (DatasetDamagedError / DatasetTruncatedError).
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


POSITION_BLOCK_ROWS = 1 << 20  # rows of positions read at a time by region_row_runs (48 MiB of float64)


def _runs_of(mask: np.ndarray, offset: int) -> np.ndarray:
    """(start, stop) row ranges [int64, K x 2] of the True runs of mask, rows counted from `offset`."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return (edges.reshape(-1, 2) + offset).astype(np.int64)


def _merge_runs(runs: Sequence[np.ndarray]) -> np.ndarray:
    """Row ranges of consecutive blocks joined where one ends where the next starts."""
    r = np.concatenate([np.asarray(x, np.int64).reshape(-1, 2) for x in runs]) if runs else np.zeros((0, 2), np.int64)
    if len(r) < 2:
        return r
    joined = [list(r[0])]
    for a, b in r[1:]:
        if a == joined[-1][1]:
            joined[-1][1] = b
        else:
            joined.append([a, b])
    return np.asarray(joined, np.int64)


def region_row_runs(path: str | Path, regions: Sequence[tuple[float, float, float, float]]) -> list[np.ndarray]:
    """Per region (x_min, x_max, y_min, y_max) [m], the row ranges (start, stop) whose TX-RX midpoint lies in it.

    One pass over the positions, POSITION_BLOCK_ROWS rows at a time (no samples are read); rows of a
    position chunk that fails its checksum are in no region.
    """
    path = Path(path)
    for b in regions:
        if len(b) != 4 or not (b[0] <= b[1] and b[2] <= b[3]):
            raise ValueError(f"a region is (x_min, x_max, y_min, y_max) with min <= max, got {b}")
    runs: list[list[np.ndarray]] = [[] for _ in regions]
    f, state = _open_for_read(path)
    with f:
        layout = _Layout(path, f, state, with_raw=False)
        for a in range(0, layout.n_complete, POSITION_BLOCK_ROWS):
            b = min(a + POSITION_BLOCK_ROWS, layout.n_complete)
            arrays, keep, _ = layout.read(["tx_pos", "rx_pos"], a, b)
            cmp_xy = np.full((b - a, 2), np.nan)
            cmp_xy[keep] = 0.5 * (arrays["tx_pos"][:, :2] + arrays["rx_pos"][:, :2])
            for k, (x0, x1, y0, y1) in enumerate(regions):
                inside = ((cmp_xy[:, 0] >= x0) & (cmp_xy[:, 0] <= x1) & (cmp_xy[:, 1] >= y0)
                          & (cmp_xy[:, 1] <= y1))
                runs[k].append(_runs_of(inside, a))
    return [_merge_runs(r) for r in runs]


def read_row_runs(path: str | Path, runs: np.ndarray, *, with_raw: bool = True) -> ScanRecords:
    """The rows in the ranges `runs` [K x 2] (start, stop) of a dataset as one ScanRecords, in row order, no truth.

    Damaged rows are flagged or left out as in read_dataset (DamagedDatasetWarning).
    """
    path = Path(path)
    runs = np.asarray(runs, np.int64).reshape(-1, 2)
    if len(runs) and (np.any(runs[:, 0] > runs[:, 1]) or np.any(runs[1:, 0] < runs[:-1, 1]) or runs[0, 0] < 0):
        raise ValueError("row runs must be non-overlapping, increasing (start, stop) pairs with start <= stop")
    f, state = _open_for_read(path)
    with f:
        layout = _Layout(path, f, state, with_raw=with_raw)
        if len(runs) and runs[-1, 1] > layout.n_complete:
            raise ValueError(f"{path}: row {int(runs[-1, 1]) - 1} is beyond the {layout.n_complete} complete rows")
        names = list(layout.ds)
        parts: dict[str, list[np.ndarray]] = {k: [] for k in names}
        damage: list[tuple[str, int, int, str]] = []
        for a, b in runs:
            arrays, _, dmg = layout.read(names, int(a), int(b))
            damage += dmg
            for k in names:
                parts[k].append(arrays[k])
        arrays = {}
        for k in names:
            dtype, tail = _SCAN_SPEC[k]
            width = tuple(layout.ds[k].shape[1:])
            arrays[k] = np.concatenate(parts[k]) if parts[k] else np.zeros((0, *width), dtype)
        rec = layout.scan_records(arrays, None)
    layout.warn(damage, stacklevel=2)
    return rec


def read_region(path: str | Path, bounds: tuple[float, float, float, float], *,
                with_raw: bool = True) -> ScanRecords:
    """The scans whose TX-RX midpoint lies in bounds (x_min, x_max, y_min, y_max) [m], without truth."""
    return read_row_runs(path, region_row_runs(path, [bounds])[0], with_raw=with_raw)
