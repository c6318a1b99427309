"""VehicleLink against the fake vehicle: ids, link loss, restart, clock jump, garbage flood, URL parsing."""

import random
import socket
import time
from collections.abc import Callable

import pytest

from hil_fake_vehicle import Bench
from hil.mavlink.connection import MAV, parse_url
from hil.mavlink.link import LinkState
from hil.mavlink.telemetry import TelemetryCapture


def test_parse_url():
    s = parse_url("serial:/dev/ttyACM0:921600")
    assert (s.device, s.baud, s.is_serial) == ("/dev/ttyACM0", 921600, True)
    assert parse_url("udpin:0.0.0.0:14550").device == "udpin:0.0.0.0:14550"
    assert parse_url("tcp:127.0.0.1:5760").baud is None
    for bad in ("", "serial:/dev/ttyACM0:fast", "foo:1:2"):
        with pytest.raises(ValueError):
            parse_url(bad)


def test_connect_heartbeat_and_ids():
    with Bench() as b:
        assert (b.link.target_system, b.link.target_component) == (1, 1)
        hb = b.vehicle  # the vehicle hears our 1 Hz GCS heartbeat from 255/190
        deadline = time.monotonic() + 3
        while time.monotonic() < deadline and not any(m.get_type() == "HEARTBEAT" for m in hb.received):
            time.sleep(0.05)
        got = [m for m in hb.received if m.get_type() == "HEARTBEAT"]
        assert got and (got[0].get_srcSystem(), got[0].get_srcComponent()) == (255, 190)
        assert got[0].type == MAV.MAV_TYPE_GCS
        assert b.link.wait_for("SYSTEM_TIME", lambda m: m.time_boot_ms > 0, timeout=2) is not None


def test_other_component_and_gcs_heartbeats_ignored():
    with Bench() as b:
        other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        mav = MAV.MAVLink(None, srcSystem=1, srcComponent=154)  # a gimbal/camera of the same vehicle
        gcs = MAV.MAVLink(None, srcSystem=250, srcComponent=190)
        for m, hb in ((mav, MAV.MAVLink_heartbeat_message(MAV.MAV_TYPE_CAMERA, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3)),
                      (gcs, MAV.MAVLink_heartbeat_message(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3))):
            other.sendto(hb.pack(m), ("127.0.0.1", b.port))
        deadline = time.monotonic() + 2
        while time.monotonic() < deadline and b.link.counters.ignored_heartbeats < 2:
            time.sleep(0.02)
        other.close()
        assert b.link.counters.ignored_heartbeats == 2
        assert (b.link.target_system, b.link.target_component) == (1, 1)


def test_link_loss_gap_flagged_no_invented_pose():
    with Bench(link_kw={"loss_timeout": 0.5}) as b:
        tel = TelemetryCapture(b.link)
        time.sleep(0.3)
        b.vehicle.go_silent(1.5)
        t_silent = time.monotonic()
        deadline = t_silent + 1.2
        while time.monotonic() < deadline and b.link.state != LinkState.LOST:
            time.sleep(0.02)
        assert b.link.state == LinkState.LOST
        deadline = time.monotonic() + 3
        while time.monotonic() < deadline and b.link.state != LinkState.CONNECTED:
            time.sleep(0.02)
        assert b.link.state == LinkState.CONNECTED
        time.sleep(0.2)
        tel.close()
        (gap,) = b.link.gaps
        assert 1.3 < gap.duration < 2.5
        assert b.link.counters.link_losses == 1
        t = tel.series["position_global"].t_bench
        assert t and not any(gap.contains(x) for x in t)  # no pose inside the gap
        assert any(x <= gap.start for x in t) and any(x >= gap.end for x in t)
        assert [e.kind for e in b.link.events].count("lost") == 1


def test_vehicle_restart_noticed():
    with Bench() as b:
        time.sleep(1.6)  # boot clock well past the 1 s threshold
        b.vehicle.restart()
        deadline = time.monotonic() + 3
        while time.monotonic() < deadline and b.link.counters.reboots == 0:
            time.sleep(0.02)
        assert b.link.counters.reboots == 1
        ev = [e for e in b.link.events if e.kind == "reboot"][0]
        assert ev.detail["new_boot_ms"] < ev.detail["previous_boot_ms"]
        assert b.link.wait_for("GPS_RAW_INT", timeout=2) is not None  # still talking to the new boot
        assert b.link.state == LinkState.CONNECTED


def test_clock_jump_noticed():
    with Bench() as b:
        time.sleep(0.2)
        b.vehicle.clock_jump(5.0)
        deadline = time.monotonic() + 2
        while time.monotonic() < deadline and b.link.counters.clock_jumps == 0:
            time.sleep(0.02)
        assert b.link.counters.clock_jumps == 1 and b.link.counters.reboots == 0


def test_garbage_and_mutated_flood():
    n_garbage, n_mutated = 5000, 5000
    rng = random.Random(12)
    with Bench() as b:
        tx = MAV.MAVLink(None, srcSystem=1, srcComponent=1)
        good = [MAV.MAVLink_attitude_message(i, 0.1, 0.2, 0.3, 0, 0, 0).pack(tx) for i in range(64)]
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        e0 = b.link.counters.receive_errors
        sent, deadline = 0, time.monotonic() + 15
        kinds = ["garbage"] * n_garbage + ["mutated"] * n_mutated
        rng.shuffle(kinds)
        for k in kinds:
            if k == "garbage":  # no 0xFD/0xFE start-of-frame byte: one "bad prefix" error per datagram
                buf = bytes(rng.choice([x for x in range(256) if x not in (0xFD, 0xFE)])
                            for _ in range(rng.randint(1, 60)))
            else:  # one byte of a valid packet flipped outside magic/len/flags/msgid: CRC-16 always catches it
                buf = bytearray(rng.choice(good))
                i = rng.choice([4, 5, 6] + list(range(10, len(buf))))
                buf[i] ^= rng.randint(1, 255)
                buf = bytes(buf)
            sock.sendto(buf, ("127.0.0.1", b.port))
            sent += 1
            while sent - (b.link.counters.receive_errors - e0) > 200 and time.monotonic() < deadline:
                time.sleep(0.001)  # pace the flood: the kernel would drop datagrams, not the parser
        while b.link.counters.receive_errors - e0 < sent and time.monotonic() < deadline:
            time.sleep(0.01)
        sock.close()
        assert b.link.counters.receive_errors - e0 == n_garbage + n_mutated
        assert b.link.counters.bad_data >= n_garbage + n_mutated
        assert b.link.wait_for("GLOBAL_POSITION_INT", timeout=2) is not None
        assert b.link.state == LinkState.CONNECTED and b.link._thread.is_alive()


def _wait(cond: Callable[[], bool], timeout: float) -> bool:
    """Poll cond() every 20 ms until true or `timeout` s passed; its last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not cond():
        time.sleep(0.02)
    return cond()


def test_reboot_during_a_link_loss_noticed_after_the_new_clock_passed_the_old():
    """2.6 s of boot clock, then a reboot and 4 s of silence: the new boot reads ~4 s > 2.6 s when heard again.

    HEARTBEAT and GPS_RAW_INT (no time_boot_ms) come first after the gap: tagged with the boot found after them."""
    with Bench(vehicle_kw={"gps_first": True}) as b:
        tel = TelemetryCapture(b.link)
        time.sleep(2.6)  # the boot clock's rate is known once the readings span 2 s
        assert b.link.boot_clock.rate == pytest.approx(1.0, abs=0.05) and b.link.boots == 1
        b.vehicle.go_silent(4.0)
        b.vehicle.restart()
        assert _wait(lambda: b.link.state == LinkState.LOST, 2.0)
        assert _wait(lambda: b.link.state == LinkState.CONNECTED and b.link.counters.reboots == 1, 6.0)
        ev = [e for e in b.link.events if e.kind == "reboot"][0]
        assert ev.detail["rule"] == "behind_silence" and ev.detail["new_boot_ms"] > ev.detail["previous_boot_ms"]
        assert b.link.boots == 2 and b.link.counters.clock_jumps == 0
        assert b.link.wait_for("ATTITUDE", timeout=2) is not None
        tel.close()
        (gap,) = b.link.gaps
        for name in ("position_global", "gps"):
            s = tel.series[name]
            assert set(s.boot) == {1, 2} and not any(gap.contains(t) for t in s.t_bench)
            assert all(bt == (1 if t <= gap.start else 2) for t, bt in zip(s.t_bench, s.boot)), name
        recs = [r for r in tel.records if r.msg.get_srcSystem() == 1]
        assert all(r.boot == (1 if r.t_bench <= gap.start else 2) for r in recs)
        assert recs[-1].boot == 2 and [r.msg_type for r in recs if r.t_bench >= gap.end][0] != "SYSTEM_TIME"


def test_long_silence_of_a_fast_clock_is_neither_reboot_nor_jump():
    """A twin-like vehicle clock at 4x real time, silent 2 s: it comes back 8 s further on, as expected."""
    with Bench(vehicle_kw={"clock_rate": 4.0}) as b:
        time.sleep(2.6)
        assert b.link.boot_clock.rate == pytest.approx(4.0, rel=0.05)
        b.vehicle.go_silent(2.0)
        assert _wait(lambda: b.link.state == LinkState.LOST, 2.0)
        assert _wait(lambda: b.link.state == LinkState.CONNECTED, 4.0)
        assert b.link.wait_for("ATTITUDE", timeout=2) is not None
        c = b.link.counters
        assert (c.link_losses, c.reboots, c.clock_jumps, b.link.boots) == (1, 0, 0, 1)
