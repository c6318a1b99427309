"""TX / RX phase centres of each recorded channel from the interpolated pose: lever arms rotated by attitude.

The telemetry position is the point the autopilot reports (for the twin: the array's reference point; for a
real PX4 the vehicle's body origin), `ref_lever_body` [m, body FLU] goes from it to the array reference point
that `ArrayGeometry`'s element offsets are measured from. Flags (gprsar.io.flags): the RTK quality at the
acquisition time; a frame without a pose (telemetry gap, before the first or after the last sample) gets
LINK_GAP and POS_NONE and NaN positions: it is kept, never placed where the vehicle was not seen.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gprsar.frames import quat_to_matrix
from gprsar.io import flags as F
from gprsar.radar.array_presets import ArrayGeometry
from hil.georef.pose_track import PoseTrack


@dataclass
class PlacedScans:
    """Per scan: TX, RX phase centres [n, 3] m ENU, attitude [n, 4] (w, x, y, z), flags [n] uint8."""

    tx_pos: np.ndarray
    rx_pos: np.ndarray
    attitude: np.ndarray
    flags: np.ndarray


def place_scans(t_vehicle: np.ndarray, channel: np.ndarray, geometry: ArrayGeometry, track: PoseTrack, *,
                ref_lever_body: np.ndarray | None = None) -> PlacedScans:
    """Phase centres of scans acquired at vehicle times t_vehicle [s] on channel rows `channel` of geometry."""
    ch = np.asarray(channel, dtype=np.int64).ravel()
    t = np.asarray(t_vehicle, dtype=np.float64).ravel()
    if ch.shape != t.shape:
        raise ValueError(f"times and channels differ in length ({t.size} vs {ch.size})")
    if ch.size and (ch.min() < 0 or ch.max() >= geometry.channels.shape[0]):
        raise ValueError(f"channel rows must lie in 0..{geometry.channels.shape[0] - 1}")
    pose = track.at(t)
    lever = np.zeros(3) if ref_lever_body is None else np.asarray(ref_lever_body, dtype=np.float64)
    tx_b = geometry.tx_offset_body[geometry.channels[ch, 0]] + lever
    rx_b = geometry.rx_offset_body[geometry.channels[ch, 1]] + lever
    tx = np.full((t.size, 3), np.nan)
    rx = np.full((t.size, 3), np.nan)
    ok = pose.ok
    if ok.any():
        rot = quat_to_matrix(pose.q_body_to_enu[ok])
        tx[ok] = pose.pos_enu[ok] + np.einsum("nij,nj->ni", rot, tx_b[ok])
        rx[ok] = pose.pos_enu[ok] + np.einsum("nij,nj->ni", rot, rx_b[ok])
    flags = np.where(ok, pose.quality, F.POS_NONE).astype(np.uint8)
    flags[~ok] |= F.LINK_GAP
    return PlacedScans(tx, rx, pose.q_body_to_enu, flags)
