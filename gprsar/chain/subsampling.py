"""Data subsampling (seed 000 Sec. 2.2, seed 001 Sec. II-B): drop flagged scans and thin over-sampled areas.

Hover, slow-downs and interrupted (re-flown) sweeps put many scans on the same spot; left in, they dominate
the coherent sum. Selection: every scan's horizontal common mid-point (TX/RX midpoint) falls in a square cell of
side `spacing`; per track (channel and sweep, or channel and direction when the dataset has no sweep index) at
most one scan per cell is kept, the one nearest the cell centre. With `spacing` at the spatial sampling
criterion (seed 001 eq. 3, `gprsar.radar.sampling_criterion`) what the imaging needs is kept. Scans that
fail `gprsar.io.flags.usable` (not RTK fixed, or corrupt) and scans off a sweep (direction 0, when the dataset
marks any scan as on a sweep) are dropped first and counted.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gprsar.io.flags import usable
from gprsar.io.records import ScanRecords


@dataclass
class SubsampleReport:
    """What the subsampling kept and dropped."""

    n_in: int
    n_dropped_flags: int
    n_dropped_off_sweep: int
    n_dropped_oversampled: int
    n_selected: int
    spacing: float
    max_per_cell_before: int
    selected_per_channel: dict[int, int] = field(default_factory=dict)


def track_keys(records: ScanRecords) -> np.ndarray:
    """Integer track id [N] per scan: (channel, sweep) when sweeps are known, else (channel, direction)."""
    ch = records.channel.astype(np.int64)
    if records.sweep is not None:
        sub = records.sweep.astype(np.int64) + 1
    elif records.direction is not None:
        sub = records.direction.astype(np.int64) + 1
    else:
        sub = np.zeros_like(ch)
    return ch * (int(sub.max(initial=0)) + 2) + sub


def select_scans(records: ScanRecords, spacing: float, keep_off_sweep: bool = False) -> tuple[np.ndarray, SubsampleReport]:
    """Indices (sorted) of the scans to process and a report; at most one per track per cell of `spacing` m."""
    if not spacing > 0:
        raise ValueError(f"subsample spacing must be > 0, got {spacing}")
    n = records.n_scans
    ok = usable(records.flags)
    n_flags = int(np.count_nonzero(~ok))
    off = np.zeros(n, bool)
    if records.direction is not None and not keep_off_sweep and np.any(records.direction != 0):
        off = (records.direction == 0) & ok
    ok &= ~off
    idx = np.nonzero(ok)[0]
    cmp_xy = 0.5 * (records.tx_pos[idx, :2] + records.rx_pos[idx, :2])
    cell = np.floor(cmp_xy / spacing).astype(np.int64)
    centre = (cell + 0.5) * spacing
    dist = np.hypot(*(cmp_xy - centre).T)
    key = track_keys(records)[idx]
    # one id per (track, cell x, cell y); keep the scan nearest the cell centre
    _, cell_id = np.unique(np.column_stack([key, cell]), axis=0, return_inverse=True)
    cell_id = cell_id.ravel()
    order = np.lexsort((dist, cell_id))
    first = np.ones(order.size, bool)
    first[1:] = cell_id[order[1:]] != cell_id[order[:-1]]
    keep = np.sort(idx[order[first]])
    counts = np.bincount(cell_id) if cell_id.size else np.zeros(1, int)
    per_ch = {int(c): int(np.count_nonzero(records.channel[keep] == c)) for c in np.unique(records.channel[keep])}
    rep = SubsampleReport(n_in=n, n_dropped_flags=n_flags, n_dropped_off_sweep=int(np.count_nonzero(off)),
                          n_dropped_oversampled=int(idx.size - keep.size), n_selected=int(keep.size),
                          spacing=float(spacing), max_per_cell_before=int(counts.max(initial=0)),
                          selected_per_channel=per_ch)
    return keep, rep


def subsample(records: ScanRecords, spacing: float, keep_off_sweep: bool = False) -> tuple[ScanRecords, SubsampleReport]:
    """The selected scans as a new ScanRecords, and the report (see `select_scans`)."""
    keep, rep = select_scans(records, spacing, keep_off_sweep)
    return records.select(keep), rep
