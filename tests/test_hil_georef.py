"""hil.georef: radar clock -> vehicle clock from triggers and from arrivals, the telemetry pose interpolated
without extrapolation or gap-bridging, TX/RX phase centres against closed-form positions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gprsar.io import flags as F
from gprsar.radar.array_presets import array_preset
from hil.georef.clock_map import ClockMapError, from_arrivals, from_triggers
from hil.georef.phase_centres import place_scans
from hil.georef.pose_track import PoseTrack, fix_quality

OFFSET, DRIFT = 12.3, 50e-6  # vehicle = OFFSET + (1 + DRIFT) radar


def _radar_times(n: int, period: float = 0.28) -> np.ndarray:
    return 1000.0 + period * np.arange(n)  # a radar clock that has run for a while


def test_clock_map_from_triggers_rejects_outliers():
    rng = np.random.default_rng(1)
    r = _radar_times(400)
    v = OFFSET + (1 + DRIFT) * r + rng.normal(0, 20e-6, r.size)
    v[[50, 300]] += 0.28  # two triggers paired with the wrong cycle
    m = from_triggers(r, v)
    assert m.n_used == r.size - 2 and m.source == "trigger"
    assert m.drift_ppm == pytest.approx(50.0, abs=1.0)
    assert np.abs(m.to_vehicle(r) - (OFFSET + (1 + DRIFT) * r)).max() < 1e-5
    assert m.residual_s == pytest.approx(20e-6, rel=0.2)
    with pytest.raises(ClockMapError):
        from_triggers([1.0], [2.0])
    with pytest.raises(ClockMapError):
        from_triggers([1.0, 1.0], [2.0, 2.0])


def test_clock_map_from_arrivals_is_the_lower_envelope():
    rng = np.random.default_rng(2)
    r = _radar_times(2000)  # 560 s
    latency = 0.003 + rng.exponential(0.010, r.size)
    m = from_arrivals(r, OFFSET + (1 + DRIFT) * r + latency, window_s=5.0)
    err = m.to_vehicle(r) - (OFFSET + (1 + DRIFT) * r)
    assert m.source == "arrival"
    assert 0.0025 < np.median(err) < 0.0045  # late by about the smallest latency, no more
    assert np.abs(err).max() < 0.006
    naive = np.polyfit(r, OFFSET + (1 + DRIFT) * r + latency, 1)  # a plain fit is late by the mean latency
    assert np.median(np.polyval(naive, r) - (OFFSET + (1 + DRIFT) * r)) > 0.012


def _circle(t):
    w, R = 0.2, 3.0
    p = np.column_stack([R * np.cos(w * t), R * np.sin(w * t), 1.5 + 0.1 * np.sin(t)])
    v = np.column_stack([-R * w * np.sin(w * t), R * w * np.cos(w * t), 0.1 * np.cos(t)])
    yaw = w * t + math.pi / 2
    q = np.column_stack([np.cos(yaw / 2), 0 * t, 0 * t, np.sin(yaw / 2)])
    return p, v, q


def _track(t_pos, t_att, t_fix=(), fix=()):
    tr = PoseTrack(max_gap_s=0.3)
    p, v, _ = _circle(t_pos)
    for k in range(t_pos.size):
        tr.add_position(t_pos[k], p[k], v[k])
    _, _, q = _circle(t_att)
    for k in range(t_att.size):
        tr.add_attitude(t_att[k], q[k])
    for t, f in zip(t_fix, fix):
        tr.add_fix(t, f)
    return tr


def test_pose_track_interpolates_inside_and_never_across_a_gap():
    t_pos = np.concatenate([np.arange(0, 10, 0.1), np.arange(11.0, 20, 0.1)])  # 1 s telemetry gap at 10 s
    t_att = np.arange(0.03, 20, 0.05)
    tr = _track(t_pos, t_att, [0.0, 12.0, 15.0], [6, 5, 3])
    t = np.array([-0.5, 0.05, 5.01, 9.85, 10.5, 11.02, 13.0, 16.0, 19.85, 25.0])
    pose = tr.at(t)
    assert pose.ok.tolist() == [False, True, True, True, False, True, True, True, True, False]
    p, _, q = _circle(t)
    ok = pose.ok
    assert np.abs(pose.pos_enu[ok] - p[ok]).max() < 1e-3
    assert np.abs(np.abs(np.sum(pose.q_body_to_enu[ok] * q[ok], axis=1)) - 1).max() < 1e-5
    assert np.all(np.isnan(pose.pos_enu[~ok]))
    assert pose.quality.tolist()[1:8] == [F.POS_RTK_FIXED] * 5 + [F.POS_RTK_FLOAT, F.POS_NONE]
    assert pose.quality[0] == F.POS_NONE  # before the first fix report
    # a repeated or reordered message is refused, not merged
    assert not tr.add_position(5.0, p[0], p[0]) and not tr.add_attitude(np.nan, q[0]) and tr.rejected == 2
    assert fix_quality(np.array([0, 3, 4, 5, 6])).tolist() == [2, 2, 2, 1, 0]


def test_phase_centres_against_closed_form():
    g = array_preset("array-3x4")
    t_pos = np.arange(0, 10, 0.1)
    tr = _track(t_pos, t_pos, [0.0], [6])
    ch = np.arange(12)
    t = np.full(12, 4.0)
    t[-1] = 50.0  # no pose after the last telemetry sample
    lever = np.array([0.0, 0.0, -0.1])
    s = place_scans(t, ch, g, tr, ref_lever_body=lever)
    p, _, _ = _circle(np.array([4.0]))
    yaw = 0.2 * 4.0 + math.pi / 2
    R = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
    want_tx = p[0] + (g.tx_offset_body[g.channels[ch, 0]] + lever) @ R.T
    want_rx = p[0] + (g.rx_offset_body[g.channels[ch, 1]] + lever) @ R.T
    assert np.abs(s.tx_pos[:11] - want_tx[:11]).max() < 2e-3
    assert np.abs(s.rx_pos[:11] - want_rx[:11]).max() < 2e-3
    assert s.flags[:11].tolist() == [F.POS_RTK_FIXED] * 11
    assert s.flags[11] == F.POS_NONE | F.LINK_GAP and np.all(np.isnan(s.tx_pos[11]))
    with pytest.raises(ValueError, match="channel"):
        place_scans(t, ch + 1, g, tr)
