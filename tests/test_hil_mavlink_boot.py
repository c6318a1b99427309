"""hil.mavlink.boot on synthetic readings: reboots (backwards, behind a silence), clock jumps, rate, stalls."""

import numpy as np
import pytest

from hil.mavlink.boot import BootTracker, boot_time_s
from hil.mavlink.connection import MAV


def feed(bt: BootTracker, t0: float, b0: float, seconds: float, rate: float = 1.0, hz: float = 20.0) -> list:
    """Readings every 1/hz s of bench time from (t0, b0) at `rate`, the socket seen empty before each."""
    out = []
    for k in range(int(seconds * hz) + 1):
        t = t0 + k / hz
        out.append(bt.update(t, b0 + rate * (t - t0), t_quiet=t - 0.5 / hz))
    return out


def test_boot_time_of_messages():
    att = MAV.MAVLink_attitude_message(12345, 0, 0, 0, 0, 0, 0)
    st = MAV.MAVLink_system_time_message(1_700_000_000_000_000, 4000)
    gps = MAV.MAVLink_gps_raw_int_message(7_000_000, 6, 0, 0, 0, 0, 0, 0, 0, 10)  # a fix time: may stand still
    servo = MAV.MAVLink_servo_output_raw_message(4_000_000_000, 0, *[1500] * 8)  # uint32 us: wraps at 71.6 min
    hb = MAV.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3)
    assert boot_time_s(att) == pytest.approx(12.345)
    assert boot_time_s(st) == pytest.approx(4.0)  # its time_boot_ms, not the Unix time_usec
    assert boot_time_s(gps) is None and boot_time_s(servo) is None and boot_time_s(hb) is None


def test_rate_estimated_robustly():
    bt = BootTracker()
    assert not any(feed(bt, 100.0, 5.0, 1.0, rate=4.0))
    assert bt.rate is None  # spans < rate_min_span_s
    feed(bt, 101.05, 5.0 + 4 * 1.05, 4.0, rate=4.0)
    assert bt.rate == pytest.approx(4.0, rel=1e-6) and bt.boots == 1
    # a few readings received late (bench stalls) do not move the Theil-Sen slope much
    t, b = bt.latest
    for k in range(1, 5):
        bt.update(t + 0.3 * k + 0.2, b + 4 * 0.3 * k, t_quiet=t)
    assert bt.rate == pytest.approx(4.0, rel=0.05)


def test_backwards_is_a_reboot_before_any_rate():
    bt = BootTracker()
    feed(bt, 0.0, 30.0, 0.5)
    ch = bt.update(0.6, 0.2, t_quiet=0.55)
    assert ch is not None and ch.kind == "reboot" and ch.detail["rule"] == "backwards" and bt.boots == 2
    assert ch.detail["previous_boot_ms"] == 30500 and ch.detail["new_boot_ms"] == 200


def test_reboot_behind_a_long_silence():
    """Old boot ran 3 s, 20 s silent, the new boot reads 15 s: its clock passed the old one, still a reboot."""
    for runs_in_gaps in (True, False):
        bt = BootTracker(clock_runs_in_gaps=runs_in_gaps)
        feed(bt, 0.0, 0.0, 3.0)
        ch = bt.update(23.0, 15.0, t_quiet=22.99)
        if runs_in_gaps:
            assert ch is not None and ch.kind == "reboot" and ch.detail["rule"] == "behind_silence"
            assert ch.detail["least_expected_ms"] == pytest.approx(3000 + 0.8 * 20000, abs=10)
            assert bt.boots == 2 and bt.rate is None
        else:  # a clock that may pause while silent: 15 s is as plausible as anything above 3 s
            assert ch is None and bt.boots == 1


def test_long_silence_without_reboot_at_speedup():
    bt = BootTracker()
    feed(bt, 0.0, 1.0, 3.0, rate=4.0)
    t, b = bt.latest
    assert bt.update(t + 10.0, b + 40.0, t_quiet=t + 9.99) is None  # 10 s silent, clock ran 40 s
    assert bt.update(t + 10.05, b + 40.2, t_quiet=t + 10.04) is None
    assert bt.boots == 1


def test_bench_stall_is_not_a_reboot():
    """The bench thread stops 5 s: the queued readings arrive late, the socket was never seen empty meanwhile."""
    bt = BootTracker()
    feed(bt, 0.0, 0.0, 3.0)
    t, b = bt.latest
    for k in range(1, 101):  # 100 queued readings drained in one burst 5 s late
        assert bt.update(t + 5.0 + 1e-4 * k, b + 0.05 * k, t_quiet=t) is None
    assert bt.update(t + 5.06, b + 5.06, t_quiet=t + 5.03) is None  # then fresh ones
    assert bt.boots == 1


def test_forward_jump_is_a_clock_jump():
    bt = BootTracker()
    feed(bt, 0.0, 0.0, 3.0)
    t, b = bt.latest
    ch = bt.update(t + 0.05, b + 5.05, t_quiet=t + 0.04)
    assert ch is not None and ch.kind == "clock_jump" and ch.detail["jump_s"] == pytest.approx(5.0)
    assert bt.boots == 1 and bt.rate is None


def test_out_of_order_readings_are_not_events():
    bt = BootTracker()
    ts = np.arange(0.0, 3.0, 0.05)
    for t in ts:  # GPS_RAW_INT a little behind ATTITUDE
        assert bt.update(t, t, t - 0.01) is None
        assert bt.update(t + 0.001, t - 0.2, t - 0.01) is None
    assert bt.boots == 1 and bt.latest[1] == pytest.approx(ts[-1])
