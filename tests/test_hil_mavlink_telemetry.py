"""Telemetry capture: .tlog round trip through pymavlink, TIMESYNC offset, RTK loss, ENU series."""

import time

import numpy as np
import pytest
from hil_fake_vehicle import Bench
from pymavlink import mavutil

from gprsar.geodesy import GeoPoint
from hil.mavlink.geo import item_enu
from hil.mavlink.telemetry import TelemetryCapture
from hil.mavlink.timesync import ClockSync


def test_tlog_round_trip(tmp_path):
    path = tmp_path / "x.tlog"
    with Bench() as b:
        tel = TelemetryCapture(b.link, tlog_path=str(path))
        time.sleep(0.5)
        tel.close()
    recs = tel.records
    assert len(recs) > 20
    conn = mavutil.mavlink_connection(str(path))
    back = []
    while (m := conn.recv_msg()) is not None:
        back.append(m)
    assert [m.get_type() for m in back] == [r.msg_type for r in recs]
    for m, r in zip(back, recs):
        assert m._timestamp == pytest.approx(r.t_wall, abs=5e-6)
        assert bytes(m.get_msgbuf()) == bytes(r.msg.get_msgbuf())


def test_timesync_offset_and_series():
    offset = 1234.5  # vehicle clock ahead of boot time by this much [s]
    with Bench(vehicle_kw={"clock_offset_s": offset}) as b:
        home = GeoPoint(47.3977418, 8.5455939, 500.0)
        tel = TelemetryCapture(b.link, home=home)
        assert tel.sync_clock(n=10, period=0.02) >= 8
        time.sleep(0.2)
        tel.close()
        vehicle_boot_minus_bench = b.vehicle._boot0  # boot_s = bench monotonic - boot0
    est = tel.clock.offset()
    assert est == pytest.approx(offset - vehicle_boot_minus_bench, abs=0.01)
    assert abs(tel.clock.drift) < 0.05
    g = tel.series["position_global"].array()
    assert np.allclose(g[:, 4:7], 0.0, atol=1e-6)  # the fake hovers at home
    enu = tel.series["position_enu"].array()
    assert np.allclose(enu[0], [2.0, 1.0, 10.0, 0.2, 0.1, 0.3])  # NED (1, 2, -10) -> ENU via hil.frames
    recs = [r for r in tel.records if r.msg_type == "ATTITUDE"]
    assert recs and all(r.t_vehicle is not None for r in recs)


def test_clock_sync_drift_and_jump():
    cs = ClockSync(window=100, jump_threshold_s=0.5)
    for k in range(50):  # vehicle clock 3 s ahead, running 100 ppm fast, 2 ms round trip
        ts1 = int(k * 0.1e9)
        t_mid = k * 0.1 + 0.001
        tc1 = int((t_mid * (1 + 1e-4) + 3.0) * 1e9)
        cs.on_reply(tc1, ts1, ts1 + 2_000_000)
    assert cs.drift == pytest.approx(1e-4, rel=1e-2)
    assert cs.offset(2.0) == pytest.approx(3.0 + 2.0e-4, abs=1e-5)
    cs.on_reply(int(20e9), int(5.0e9), int(5.0e9) + 2_000_000)
    assert len(cs.jumps) == 1 and len(cs.samples) == 1


def test_rtk_loss_flagged():
    with Bench() as b:
        tel = TelemetryCapture(b.link)
        time.sleep(0.2)
        b.vehicle.fix_type = 5  # RTK float
        time.sleep(0.3)
        b.vehicle.fix_type = 6
        time.sleep(0.3)
        tel.close()
    (loss,) = tel.rtk_losses
    assert loss.fix_type == 5 and loss.end is not None and 0.15 < loss.end - loss.start < 0.6
    assert not tel.rtk_fixed_at((loss.start + loss.end) / 2) and tel.latest_fix_type == 6


def test_item_enu_hand_case():
    home = GeoPoint(47.0, 8.0, 400.0)
    e, n, u = item_enu(int(47.0 * 1e7) + 9, int(8.0 * 1e7), 410.0, home)  # 9e-7 deg north ~ 0.1 m
    assert e == pytest.approx(0.0, abs=1e-6) and n == pytest.approx(0.1001, abs=2e-4) and u == pytest.approx(10.0)
