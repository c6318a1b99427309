"""Radar trigger timeline: cadence, switching order, closed-form element positions, measured-vs-true errors."""

import math

import numpy as np
import pytest

from gprsar.io import flags as F
from gprsar.radar.array_presets import array_preset
from sim.flight.flight_log import FlightLog
from sim.trigger.radar_trigger import interp_hermite, interp_quat, radar_timeline, trigger_times

RTK_LEVER = np.array([0.0, 0.0, 0.52])
RF_LEVER = np.array([0.12, 0.0, 0.02])
Q_YAW90 = np.array([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])  # body x -> ENU +y


def synthetic_log(duration=20.0, speed=0.5, rtk_sigma=0.0, rtk_rate=10.0, seed=0, quality=None, rf=None):
    """Level flight along +y at `speed` and 1.5 m, RTK fixes of the antenna with white noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration + 1e-9, 0.02)
    n = t.size
    pos = np.column_stack([np.full(n, 0.3), -1.0 + speed * t, np.full(n, 1.5)])
    vel = np.tile([0.0, speed, 0.0], (n, 1))
    q = np.tile(Q_YAW90, (n, 1))
    sweep = np.where((t > 2.0) & (t < duration - 2.0), 0, -1).astype(np.int32)
    tm = np.arange(0.0, duration + 1e-9, 1.0 / rtk_rate)
    # antenna: body (0, 0, 0.52) is straight up at any yaw for a level vehicle
    ant = np.column_stack([np.full(tm.size, 0.3), -1.0 + speed * tm, np.full(tm.size, 1.5 + 0.52)])
    ant = ant + rng.normal(0.0, 1.0, ant.shape) * rtk_sigma
    qual = np.zeros(tm.size, dtype=np.int8) if quality is None else quality(tm)
    rf_t = t.copy()
    rf_h = np.full(n, 1.5 + RF_LEVER[2]) if rf is None else rf(t)
    z3 = np.zeros((n, 3))
    return FlightLog(
        t=t, pos_enu=pos, vel_enu=vel, q_body_to_enu=q, angvel_body=z3, wind_enu=z3, est_pos_enu=pos,
        est_vel_enu=vel, est_q_body_to_enu=q, est_height_agl=np.full(n, 1.5), height_agl_true=np.full(n, 1.5),
        ref_pos_enu=pos, ref_vel_enu=vel, thrust=np.zeros((n, 6)), sweep=sweep,
        direction=np.where(sweep >= 0, 1, 0).astype(np.int8), rtk_t_meas=tm, rtk_t_avail=tm + 0.05,
        rtk_pos_enu=ant, rtk_quality=qual, rf_t=rf_t, rf_range=rf_h, rf_height=rf_h,
        rtk_lever_body=RTK_LEVER, rangefinder_lever_body=RF_LEVER)


def test_cadence_and_switching_order_array_3x4():
    g = array_preset("array-3x4")
    tl = radar_timeline(synthetic_log(), g, seed=1)
    t_unique = np.unique(tl.t)
    dt = np.diff(t_unique)
    assert np.median(dt) == pytest.approx(0.280 / 6, rel=1e-3)
    assert np.all(np.abs(dt - 0.280 / 6) < 1e-3)
    # 12 channels per 280 ms, two per step, in the order of geometry.steps
    per_step = tl.channel.reshape(-1, 2)
    steps = np.array(g.steps)
    assert np.array_equal(per_step, steps[tl.step[::2]])
    k0 = int(np.argmax(tl.step[::2] == 0))
    cycle = per_step[k0:k0 + 6]
    assert np.array_equal(cycle, steps) and sorted(cycle.ravel()) == list(range(12))
    assert np.all(np.diff(tl.step[::2]) % 6 == 1)
    span = tl.t[2 * k0 + 11] - tl.t[2 * k0]
    assert span == pytest.approx(0.280 * 5 / 6, rel=1e-3)
    assert np.all(tl.sweep == 0) and np.all(tl.flags & F.OFF_SWEEP == 0)


def test_single_1x2_records_both_rx_per_trigger():
    g = array_preset("single-1x2")
    tl = radar_timeline(synthetic_log(), g, seed=2)
    assert np.array_equal(tl.channel.reshape(-1, 2), np.tile([0, 1], (tl.n // 2, 1)))
    assert np.median(np.diff(np.unique(tl.t))) == pytest.approx(g.step_duration, rel=1e-3)


def test_positions_closed_form_for_a_level_vehicle():
    g = array_preset("array-3x4")
    log = synthetic_log()
    tl = radar_timeline(log, g, seed=3)
    # yaw 90 deg, level: body (x, y, z) -> ENU (-y, x, z)
    p = np.column_stack([np.full(tl.n, 0.3), -1.0 + 0.5 * tl.t, np.full(tl.n, 1.5)])
    tx_b = g.tx_offset_body[g.channels[tl.channel, 0]]
    rx_b = g.rx_offset_body[g.channels[tl.channel, 1]]
    rot = lambda b: np.column_stack([-b[:, 1], b[:, 0], b[:, 2]])  # noqa: E731
    assert np.allclose(tl.tx_pos_true, p + rot(tx_b), atol=1e-12)
    assert np.allclose(tl.rx_pos_true, p + rot(rx_b), atol=1e-12)
    # noise-free RTK along a straight line: the interpolated fix + lever arm is exact
    assert np.allclose(tl.tx_pos, tl.tx_pos_true, atol=1e-9)
    assert np.allclose(tl.rx_pos, tl.rx_pos_true, atol=1e-9)
    assert np.allclose(tl.height_agl, 1.5, atol=1e-12) and np.all(tl.flags == F.POS_RTK_FIXED)
    assert np.allclose(tl.q_body_to_enu, Q_YAW90)


def test_measured_minus_true_matches_the_rtk_noise():
    sigma = 0.005
    g = array_preset("array-3x4")
    tl = radar_timeline(synthetic_log(duration=200.0, rtk_sigma=sigma, seed=4), g, seed=4)
    err = tl.tx_pos - tl.tx_pos_true
    # linear interpolation between two independent fixes: variance sigma^2 ((1-f)^2 + f^2), mean 2/3 sigma^2
    expected = sigma * math.sqrt(2.0 / 3.0)
    for k in range(3):
        assert np.std(err[:, k]) == pytest.approx(expected, rel=0.1)
        assert abs(np.mean(err[:, k])) < 4 * sigma / math.sqrt(2000)


def test_flags_quality_dropout_gap_and_off_sweep():
    g = array_preset("single-1x2")
    def quality(tm):
        return np.where((tm > 5.0) & (tm < 7.0), F.POS_RTK_FLOAT, F.POS_RTK_FIXED).astype(np.int8)

    rf = lambda t: np.where((t > 10.0) & (t < 11.0), np.nan, 1.52)  # noqa: E731
    log = synthetic_log(quality=quality, rf=rf)
    keep = (log.rtk_t_meas < 13.0) | (log.rtk_t_meas > 14.0)  # a 1.1 s RTK gap
    log.rtk_t_meas, log.rtk_t_avail = log.rtk_t_meas[keep], log.rtk_t_avail[keep]
    log.rtk_pos_enu, log.rtk_quality = log.rtk_pos_enu[keep], log.rtk_quality[keep]
    tl = radar_timeline(log, g, seed=5, include_off_sweep=True)
    q = F.position_quality(tl.flags)
    assert np.all(q[(tl.t > 5.2) & (tl.t < 6.8)] == F.POS_RTK_FLOAT)
    assert np.all(q[(tl.t > 8.0) & (tl.t < 9.0)] == F.POS_RTK_FIXED)
    drop = (tl.flags & F.RANGEFINDER_DROPOUT) > 0
    assert np.all(drop[(tl.t > 10.05) & (tl.t < 10.95)]) and not drop[(tl.t > 11.1) & (tl.t < 12.0)].any()
    assert np.all(np.isnan(tl.height_agl[drop]))
    gap = (tl.flags & F.POSITION_INTERPOLATED) > 0
    assert np.all(gap[(tl.t > 13.05) & (tl.t < 13.95)]) and not gap[tl.t < 12.9].any()
    off = (tl.flags & F.OFF_SWEEP) > 0
    assert np.array_equal(off, tl.sweep < 0) and off.any() and (~off).any()
    assert np.all(tl.direction[off] == 0)


def test_interpolation_helpers():
    t_log = np.linspace(0.0, 2.0, 21)
    p = np.column_stack([t_log**3, t_log**2, t_log])
    v = np.column_stack([3 * t_log**2, 2 * t_log, np.ones_like(t_log)])
    t = np.linspace(0.05, 1.95, 37)
    assert np.allclose(interp_hermite(t_log, p, v, t), np.column_stack([t**3, t**2, t]), atol=1e-12)
    yaw = np.linspace(0.0, 1.0, 21)
    q = np.column_stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)])
    qi = interp_quat(t_log, q, t)
    assert np.allclose(2 * np.arctan2(qi[:, 3], qi[:, 0]), t / 2.0, atol=1e-4)
    with pytest.raises(ValueError, match="t_end"):
        trigger_times(1.0, 1.0, array_preset("array-3x4"), np.random.default_rng(0))


def test_georef_autopilot_uses_the_fused_estimate_not_the_rtk_fixes():
    """georef="autopilot": scans at the estimator's reference point (here: truth + a known 3 cm offset east),
    whatever the RTK fixes say (here: 5 cm white noise); "rtk" follows the noisy fixes; a bad name is refused."""
    g = array_preset("array-3x4")
    log = synthetic_log(rtk_sigma=0.05, seed=9)
    shifted = FlightLog(**{**{f: getattr(log, f) for f in log.__dataclass_fields__},
                           "est_pos_enu": log.pos_enu + np.array([0.03, 0.0, 0.0])})
    ap = radar_timeline(shifted, g, seed=6, georef="autopilot")
    err = ap.tx_pos - ap.tx_pos_true
    assert np.allclose(err, [0.03, 0.0, 0.0], atol=1e-9)
    assert np.allclose(ap.rx_pos - ap.rx_pos_true, [0.03, 0.0, 0.0], atol=1e-9)
    rtk = radar_timeline(shifted, g, seed=6)
    assert np.array_equal(rtk.t, ap.t) and np.array_equal(rtk.flags, ap.flags)
    assert np.sqrt(np.mean((rtk.tx_pos - rtk.tx_pos_true) ** 2)) > 0.02  # the white noise of the fixes
    with pytest.raises(ValueError, match="georef"):
        radar_timeline(shifted, g, seed=6, georef="gps")


def test_given_trigger_events_replace_the_clock_model():
    """A radar's own trigger events (a recorded flight's) give the timeline the clock model would have given for
    them: the same rows; events outside the log dropped; malformed events refused with the reason."""
    g, log = array_preset("array-3x4"), synthetic_log()
    drawn = radar_timeline(log, g, seed=3, include_off_sweep=True)
    first = np.r_[0, np.flatnonzero(np.diff(drawn.t) != 0) + 1]  # one row per event
    events = (np.r_[drawn.t[first], 99.0], np.r_[drawn.step[first], 0], np.r_[drawn.cycle[first], 999])
    given = radar_timeline(log, g, seed=12345, include_off_sweep=True, events=events)
    for name in ("t", "channel", "step", "cycle", "tx_pos_true", "tx_pos", "rx_pos", "flags", "sweep"):
        assert np.array_equal(getattr(given, name), getattr(drawn, name)), name
    shifted = radar_timeline(log, g, seed=3, events=(drawn.t[first] + 0.1, drawn.step[first], drawn.cycle[first]))
    # the positions follow the given times: 0.1 s later is 5 cm further along +y at 0.5 m/s
    back = np.interp(shifted.t - 0.1, drawn.t, drawn.tx_pos_true[:, 1])
    assert shifted.n > 0 and np.allclose(shifted.tx_pos_true[:, 1] - back, 0.05, atol=1e-9)
    t, st, cy = events
    with pytest.raises(ValueError, match="one length"):
        radar_timeline(log, g, seed=3, events=(t, st[:-1], cy))
    with pytest.raises(ValueError, match="time order"):
        radar_timeline(log, g, seed=3, events=(t[::-1], st, cy))
    with pytest.raises(ValueError, match="steps must lie in 0..5"):
        radar_timeline(log, g, seed=3, events=(t, st + 6, cy))
