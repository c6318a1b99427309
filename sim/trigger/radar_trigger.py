"""Radar trigger timeline: acquisition events at the radar's own cadence along the flown path.

The radar free-runs through its switching sequence (`ArrayGeometry.steps`, one step every `step_duration`;
array-3x4: six steps of two channels, 12 channels per 280 ms; single-1x2: both RX every trigger) from a random
clock phase, with a small clock-rate error and timing jitter. Each event row (one per channel) carries
- the TRUE TX / RX phase-centre positions: true pose at the trigger time (Hermite position, slerp-like
  attitude interpolation of the flight log) plus the body offsets rotated by the true attitude;
- the MEASURED positions, as the real system georeferences them after the flight: RTK antenna fixes
  interpolated to the trigger time by their measurement epochs (so the RTK latency does not shift them),
  plus the lever arm from the RTK antenna to each element rotated by the *estimated* attitude;
- the measured height above ground (latest rangefinder sample, moved to the array centre), flags
  (gprsar.io.flags: RTK state, RANGEFINDER_DROPOUT, POSITION_INTERPOLATED, OFF_SWEEP), sweep and direction.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from gprsar.frames import quat_to_matrix
from gprsar.io import flags as F
from gprsar.radar.array_presets import ArrayGeometry
from sim.flight.flight_log import FlightLog


@dataclass
class TriggerTimeline:
    """One row per recorded channel (both channels of a step share the trigger time)."""

    t: np.ndarray  # [N] trigger time [s]
    channel: np.ndarray  # [N] int16 row of geometry.channels
    step: np.ndarray  # [N] int16 index into geometry.steps
    cycle: np.ndarray  # [N] int32 switching-cycle counter
    tx_pos_true: np.ndarray  # [N, 3] ENU [m]
    rx_pos_true: np.ndarray  # [N, 3]
    tx_pos: np.ndarray  # [N, 3] measured (RTK or autopilot estimate + estimated attitude + lever arm)
    rx_pos: np.ndarray  # [N, 3]
    q_body_to_enu: np.ndarray  # [N, 4] true attitude
    q_body_to_enu_est: np.ndarray  # [N, 4] estimated attitude
    height_agl: np.ndarray  # [N] measured height of the array centre above ground [m], nan = dropout
    height_agl_true: np.ndarray  # [N]
    flags: np.ndarray  # [N] uint8, gprsar.io.flags
    sweep: np.ndarray  # [N] int32, -1 off sweep
    direction: np.ndarray  # [N] int8

    @property
    def n(self) -> int:
        """Number of rows."""
        return int(self.t.shape[0])

    def select(self, mask: np.ndarray) -> "TriggerTimeline":
        """Rows where mask (bool or index array) selects."""
        return TriggerTimeline(**{f.name: getattr(self, f.name)[mask] for f in fields(self)})


def interp_quat(t_log: np.ndarray, q_log: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Attitude at times t by normalised linear interpolation of the logged quaternions (sign-aligned)."""
    i = np.clip(np.searchsorted(t_log, t, side="right") - 1, 0, len(t_log) - 2)
    f = np.clip((t - t_log[i]) / (t_log[i + 1] - t_log[i]), 0.0, 1.0)[:, None]
    q0, q1 = q_log[i], q_log[i + 1]
    q1 = np.where(np.sum(q0 * q1, axis=1, keepdims=True) < 0, -q1, q1)
    q = (1 - f) * q0 + f * q1
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def interp_hermite(t_log: np.ndarray, p: np.ndarray, v: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Positions at times t by cubic Hermite interpolation of logged positions p and velocities v [N, 3]."""
    i = np.clip(np.searchsorted(t_log, t, side="right") - 1, 0, len(t_log) - 2)
    h = (t_log[i + 1] - t_log[i])[:, None]
    s = np.clip((t - t_log[i])[:, None] / h, 0.0, 1.0)
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * p[i] + h10 * h * v[i] + h01 * p[i + 1] + h11 * h * v[i + 1]


def trigger_times(t_start: float, t_end: float, geometry: ArrayGeometry, rng: np.random.Generator,
                  clock_ppm: float = 50.0, jitter: float = 20e-6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t [M], step index [M], cycle [M]) of the free-running radar between t_start and t_end [s]."""
    if t_end <= t_start:
        raise ValueError(f"trigger window must have t_end > t_start, got {t_start}, {t_end}")
    period = geometry.step_duration * (1.0 + rng.uniform(-clock_ppm, clock_ppm) * 1e-6)
    phase = rng.uniform(0.0, geometry.step_duration)
    n = int(np.floor((t_end - t_start - phase) / period)) + 1
    k = np.arange(max(n, 0))
    t = t_start + phase + k * period + rng.normal(0.0, jitter, k.size)
    keep = (t >= t_start) & (t <= t_end)
    n_steps = len(geometry.steps)
    return t[keep], (k % n_steps)[keep], (k // n_steps)[keep]


def _checked_events(events: tuple[np.ndarray, np.ndarray, np.ndarray], log: FlightLog,
                    geometry: ArrayGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Given trigger events (t [s], step, cycle) in time order inside the log; ValueError naming what is wrong."""
    te, step, cycle = (np.asarray(a).reshape(-1) for a in events)
    if not (te.size == step.size == cycle.size):
        raise ValueError(f"trigger events need t, step and cycle of one length, got {te.size}, {step.size}, "
                         f"{cycle.size}")
    if te.size and (not np.all(np.isfinite(te)) or np.any(np.diff(te) < 0)):
        raise ValueError("trigger event times must be finite and in time order")
    if te.size and (step.min() < 0 or step.max() >= len(geometry.steps)):
        raise ValueError(f"trigger event steps must lie in 0..{len(geometry.steps) - 1}")
    inside = (te >= log.t[0]) & (te <= log.t[-1])
    return te[inside].astype(np.float64), step[inside].astype(np.int64), cycle[inside].astype(np.int64)


def _rtk_at(log: FlightLog, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """RTK antenna position interpolated to t by fix epoch, position-quality code and interpolated-gap flag."""
    ok = np.all(np.isfinite(log.rtk_pos_enu), axis=1)
    tm, pm, qm = log.rtk_t_meas[ok], log.rtk_pos_enu[ok], log.rtk_quality[ok].astype(np.int64)
    n = t.shape[0]
    if tm.size < 2:
        return np.full((n, 3), np.nan), np.full(n, F.POS_NONE), np.zeros(n, dtype=bool)
    order = np.argsort(tm, kind="stable")
    tm, pm, qm = tm[order], pm[order], qm[order]
    nominal = float(np.median(np.diff(log.rtk_t_meas[np.argsort(log.rtk_t_meas)])))
    i = np.searchsorted(tm, t, side="right") - 1
    inside = (i >= 0) & (i < tm.size - 1)
    ic = np.clip(i, 0, tm.size - 2)
    gap = tm[ic + 1] - tm[ic]
    f = np.clip((t - tm[ic]) / np.where(gap > 0, gap, 1.0), 0.0, 1.0)[:, None]
    pos = (1 - f) * pm[ic] + f * pm[ic + 1]
    quality = np.maximum(qm[ic], qm[ic + 1])
    quality = np.where(inside, quality, F.POS_NONE)
    interpolated = inside & (gap > 1.5 * nominal)
    return pos, quality, interpolated


GEOREF_SOURCES = ("rtk", "autopilot")  # what the recorded scan positions come from (see radar_timeline)
# the autopilot's position and attitude streams as a bench receives them (PX4's LOCAL_POSITION_NED and
# ATTITUDE_QUATERNION defaults, the twin's too: hil/twin/telemetry.py) [s]
AUTOPILOT_POSITION_PERIOD_S = 0.1
AUTOPILOT_ATTITUDE_PERIOD_S = 0.05


def stream_samples(t: np.ndarray, period: float) -> np.ndarray:
    """Indices of the first log row at or after each multiple of period [s] (a stream sampled from the log)."""
    k = np.floor(np.asarray(t, dtype=np.float64) / period + 1e-9)
    return np.flatnonzero(np.diff(k, prepend=k[0] - 1) > 0)


def radar_timeline(log: FlightLog, geometry: ArrayGeometry, seed: int, *, include_off_sweep: bool = False,
                   clock_ppm: float = 50.0, jitter: float = 20e-6, georef: str = "rtk",
                   events: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> TriggerTimeline:
    """Trigger timeline of the radar along the flown `log` (events off the sweeps dropped unless asked).

    events: the radar's own trigger events (t [s] on the log's clock, step, cycle), as a radar that ran on this
    flight fired them (the twin's virtual radar: hil.twin.virtual_radar.trigger_events); drawn from the
    free-running clock model (trigger_times) otherwise. The trigger phase alone moves a small target's PSCR by
    up to 2 dB at the shipped 0.5 m/s and 280 ms cycle (14 cm between one channel's A-scans along track), so a
    comparison with a recorded flight has to use its triggers.

    georef: "rtk" places the scans at the RTK receiver's fixes interpolated to the trigger (the payload computer
    of seed 001 tags each A-scan so), "autopilot" at the flight controller's fused estimate of the reference
    point (IMU + RTK) as a bench recording gets it over MAVLink: streamed every AUTOPILOT_POSITION_PERIOD_S
    (position, velocity) and AUTOPILOT_ATTITUDE_PERIOD_S (attitude), interpolated as hil.georef.pose_track
    does; both with the estimated attitude and the lever arms. The position-quality flags follow the RTK state
    either way."""
    if georef not in GEOREF_SOURCES:
        raise ValueError(f"georef must be one of {GEOREF_SOURCES}, got {georef!r}")
    if log.t.size < 2:
        raise ValueError("FlightLog needs at least 2 samples")
    if events is None:
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 3]))
        te, step, cycle = trigger_times(float(log.t[0]), float(log.t[-1]), geometry, rng, clock_ppm, jitter)
    else:
        te, step, cycle = _checked_events(events, log, geometry)
    j = np.clip(np.searchsorted(log.t, te, side="right") - 1, 0, log.t.size - 1)
    sweep = log.sweep[j].astype(np.int32)
    direction = log.direction[j].astype(np.int8)
    if not include_off_sweep:
        keep = sweep >= 0
        te, step, cycle, j, sweep, direction = te[keep], step[keep], cycle[keep], j[keep], sweep[keep], direction[keep]
    # true and estimated pose at the triggers
    p_ref = interp_hermite(log.t, log.pos_enu, log.vel_enu, te)
    q_true = interp_quat(log.t, log.q_body_to_enu, te)
    q_est = interp_quat(log.t, log.est_q_body_to_enu, te)
    r_true = quat_to_matrix(q_true)
    r_est = quat_to_matrix(q_est)
    p_ant, quality, interpolated = _rtk_at(log, te)
    h_true = np.interp(te, log.t, log.height_agl_true)
    # latest rangefinder sample, moved from the sensor to the array centre with the estimated attitude
    if log.rf_t.size:
        k = np.searchsorted(log.rf_t, te, side="right") - 1
        h_rf = np.where(k >= 0, log.rf_height[np.clip(k, 0, None)], np.nan)
    else:
        h_rf = np.full(te.shape, np.nan)
    h_meas = h_rf - r_est[:, 2, :] @ log.rangefinder_lever_body
    base = quality.astype(np.uint8) & F.POS_QUALITY_MASK
    base |= np.where(interpolated, F.POSITION_INTERPOLATED, 0).astype(np.uint8)
    base |= np.where(np.isfinite(h_meas), 0, F.RANGEFINDER_DROPOUT).astype(np.uint8)
    base |= np.where(sweep >= 0, 0, F.OFF_SWEEP).astype(np.uint8)
    # one row per channel of each step
    steps = np.array(geometry.steps, dtype=np.int64)  # [S, k]
    per = steps.shape[1]
    rows = np.repeat(np.arange(te.size), per)
    ch = steps[step].reshape(-1)
    tx_id = geometry.channels[ch, 0].astype(np.int64)
    rx_id = geometry.channels[ch, 1].astype(np.int64)
    tx_b, rx_b = geometry.tx_offset_body[tx_id], geometry.rx_offset_body[rx_id]
    rt, re = r_true[rows], r_est[rows]
    lever = log.rtk_lever_body
    tx_true = p_ref[rows] + np.einsum("nij,nj->ni", rt, tx_b)
    rx_true = p_ref[rows] + np.einsum("nij,nj->ni", rt, rx_b)
    if georef == "rtk":
        tx_meas = p_ant[rows] + np.einsum("nij,nj->ni", re, tx_b - lever)
        rx_meas = p_ant[rows] + np.einsum("nij,nj->ni", re, rx_b - lever)
    else:
        kp = stream_samples(log.t, AUTOPILOT_POSITION_PERIOD_S)
        ka = stream_samples(log.t, AUTOPILOT_ATTITUDE_PERIOD_S)
        p_est = interp_hermite(log.t[kp], log.est_pos_enu[kp], log.est_vel_enu[kp], te)
        ra = quat_to_matrix(interp_quat(log.t[ka], log.est_q_body_to_enu[ka], te))[rows]
        tx_meas = p_est[rows] + np.einsum("nij,nj->ni", ra, tx_b)
        rx_meas = p_est[rows] + np.einsum("nij,nj->ni", ra, rx_b)
    return TriggerTimeline(
        t=te[rows], channel=ch.astype(np.int16), step=step[rows].astype(np.int16),
        cycle=cycle[rows].astype(np.int32), tx_pos_true=tx_true, rx_pos_true=rx_true, tx_pos=tx_meas,
        rx_pos=rx_meas, q_body_to_enu=q_true[rows], q_body_to_enu_est=q_est[rows], height_agl=h_meas[rows],
        height_agl_true=h_true[rows], flags=base[rows], sweep=sweep[rows], direction=direction[rows])
