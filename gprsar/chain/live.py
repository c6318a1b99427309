"""Live (incremental) imaging: update the 3D PSM image after every sweep (GitHub issue 5).

Every stage before the interpolation works per scan or per track (channel, sweep), so a new sweep is
preprocessed on its own exactly as the batch chain would do it, provided the few global choices are fixed in
advance: the reference height (`h_ref`, from the config or the constructor), the image area, and the average
subtraction per sweep (`average_scope = "sweep"`; the batch chain with the same config gives the same image).
State kept between sweeps: per direction (joint interpolation) or per (direction, channel) the preprocessed
traces, their CMP positions, the sparse interpolation weights and the per-channel partial data grids, plus the
per-channel trace energy for the equalization; per direction the PSM image. A new sweep:
 - re-triangulates only the point sets it adds to, and re-interpolates only the grid cells whose barycentric
   weights changed (W_new @ X on those rows; a channel missing from the previous state is computed whole);
 - re-migrates only its direction (PSM is linear in the gridded data, and the grid is the running state);
 - re-combines the channels (equalization weights from the current data) and re-co-registers the directions.
After the last sweep the image equals `run_chain` on all sweeps with the same config (tested).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from scipy import sparse

from gprsar.image import Image3D
from gprsar.chain.interpolation import delaunay_weights
from gprsar.chain.pipeline import (ChainConfig, ChainResult, GroupGrid, channel_partials, combine_groups, image_grid,
                                   migrate, prepare_scans)
from gprsar.io.records import ScanRecords


@dataclasses.dataclass
class _Track:
    traces: list[np.ndarray]
    cmp_xy: list[np.ndarray]
    channel: list[np.ndarray]
    weights: sparse.csr_matrix | None = None
    partials: dict[int, np.ndarray] = dataclasses.field(default_factory=dict)  # channel -> [nx, ny, Ns']
    mask: np.ndarray | None = None


class LiveImager:
    """Incremental PSM imager over a fixed area; `add_sweep` returns the updated image."""

    def __init__(self, config: ChainConfig, area: tuple[float, float, float, float], h_ref: float | None = None):
        if config.average_scope != "sweep":
            raise ValueError("live imaging needs average_scope='sweep' (a per-channel mean over the whole flight "
                             "is not known until the end)")
        if config.method != "psm":
            raise ValueError(f"live imaging supports method 'psm' only, got {config.method!r}")
        h = h_ref if h_ref is not None else config.h_ref
        if h is None:
            raise ValueError("live imaging needs a fixed reference height: pass h_ref or set config.h_ref")
        self.config = dataclasses.replace(config, area=tuple(area), h_ref=float(h))
        self.h_ref = float(h)
        self.z = self.config.z_axis()
        self.result = ChainResult(images={}, h_ref=self.h_ref)
        self._tracks: dict[tuple[int, int | None], _Track] = {}
        self._sumsq: dict[tuple[int, int], float] = {}
        self._count: dict[tuple[int, int], int] = {}
        self._images: dict[int, np.ndarray] = {}
        self._masks: dict[int, np.ndarray] = {}
        self._axes: tuple[float, float] | None = None  # (t0 of the prepared traces, dt)
        self._signature: tuple | None = None
        self.gx: np.ndarray | None = None
        self.gy: np.ndarray | None = None
        self.n_sweeps = 0
        self.last_update_s = 0.0

    def _check(self, rec: ScanRecords) -> None:
        sig = (rec.dt, rec.t0, rec.samples.shape[1], rec.f_min, rec.f_max, rec.channels.tobytes())
        if self._signature is None:
            self._signature = sig
            self.gx, self.gy = image_grid(rec, self.config)
        elif sig != self._signature:
            raise ValueError("sweep has a different time axis, band or channel table than the previous sweeps")

    def add_sweep(self, records: ScanRecords) -> Image3D:
        """Add the scans of one sweep (any direction) and return the updated image."""
        t_start = time.perf_counter()
        if records.n_scans == 0:
            raise ValueError("empty sweep")
        self._check(records)
        prep = prepare_scans(records, self.config, self.h_ref, self.result)
        self.n_sweeps += 1
        if prep is None or prep.traces.shape[0] == 0:
            self.result.notes.append(f"sweep {self.n_sweeps}: no usable scan")
            return self.image()
        self._axes = (prep.t0, prep.dt)
        touched_groups = set()
        joint = self.config.interp_channels == "joint"
        for g in np.unique(prep.group):
            for c in ([None] if joint else np.unique(prep.channel[prep.group == g])):
                sel = (prep.group == g) if c is None else (prep.group == g) & (prep.channel == c)
                key = (int(g), None if c is None else int(c))
                tr = self._tracks.setdefault(key, _Track([], [], []))
                tr.traces.append(prep.traces[sel])
                tr.cmp_xy.append(prep.cmp_xy[sel])
                tr.channel.append(prep.channel[sel])
                for ch in np.unique(prep.channel[sel]):
                    k2 = (int(g), int(ch))
                    xs = prep.traces[sel][prep.channel[sel] == ch].astype(np.float64)
                    self._sumsq[k2] = self._sumsq.get(k2, 0.0) + float(np.sum(xs**2))
                    self._count[k2] = self._count.get(k2, 0) + int(xs.size)
                if self._regrid(tr):
                    touched_groups.add(int(g))
        f_band = self.config.band if self.config.band else (records.f_min, records.f_max)
        for g in touched_groups:
            gg = GroupGrid(joint, {}, {}, {}, {})
            for (gk, _), tr in self._tracks.items():
                if gk != g or tr.mask is None:
                    continue
                for ch, part in tr.partials.items():
                    gg.partials[ch] = part
                    gg.masks[ch] = tr.mask
                    gg.sumsq[ch] = self._sumsq[(g, ch)]
                    gg.count[ch] = self._count[(g, ch)]
            data, mask = gg.combined(self.config.equalize)
            self._masks[g] = mask
            self._images[g] = migrate(data, mask, prep, self.gx, self.gy, self.z, self.h_ref, self.config, f_band)
        img = self.image()
        self.last_update_s = time.perf_counter() - t_start
        return img

    def _regrid(self, tr: _Track) -> bool:
        """Update one track's partial grids; only grid rows whose weights changed are recomputed."""
        pts = np.concatenate(tr.cmp_xy)
        if pts.shape[0] < 3:
            return False
        x = np.concatenate(tr.traces)
        ch = np.concatenate(tr.channel)
        gw = delaunay_weights(pts, self.gx, self.gy, self.config.interp_max_gap)
        w_new = gw.weights
        shape = gw.mask.shape
        if tr.weights is None:
            tr.partials = channel_partials(w_new, ch, x, shape)
        else:
            n_old = tr.weights.shape[1]
            diff = (w_new[:, :n_old] - tr.weights).tocsr()
            diff.eliminate_zeros()
            changed = np.diff(diff.indptr) > 0
            changed |= np.diff(w_new[:, n_old:].tocsr().indptr) > 0
            rows = np.nonzero(changed)[0]
            tr.partials = channel_partials(w_new, ch, x, shape, rows=rows, out=tr.partials)
            self.result.counts["live_rows_updated"] = self.result.counts.get("live_rows_updated", 0) + rows.size
        tr.weights = w_new
        tr.mask = gw.mask
        return True

    def image(self) -> Image3D:
        """The current image (zeros before the first migrated sweep)."""
        if self.gx is None:
            raise ValueError("no sweep added yet")
        if not self._images:
            data = np.zeros((self.gx.size, self.gy.size, self.z.size), np.complex64)
            support = np.zeros((self.gx.size, self.gy.size), bool)
        else:
            data = combine_groups(dict(self._images), self.config, self.result, "psm").astype(np.complex64)
            support = np.logical_or.reduce(list(self._masks.values()))
        return Image3D(self.gx, self.gy, self.z, data, support,
                       {"method": "psm", "live": True, "n_sweeps": self.n_sweeps, "h_ref": self.h_ref})
