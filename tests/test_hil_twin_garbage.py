"""Robustness: random, mutated, truncated and oversize datagrams (tests/garbage_packets.py) to the twin's port:
no crash, every datagram read (paced to the vehicle's reading, so the kernel has no reason to drop one), still
answering afterwards. 1.2e4 datagrams in the fast suite, 10^6 in the slow one (`make test-slow`)."""

from __future__ import annotations

import logging
import socket
import time
from collections import deque
from collections.abc import Callable

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from hil.twin.vehicle import TwinVehicle
from tests.garbage_packets import GarbageStats, garbage_datagrams
from tests.twin_helpers import make_twin
from tests.udp_ports import free_udp_port

logger = logging.getLogger(__name__)
M = mavlink2
IN_FLIGHT_DATAGRAMS = 128  # sent but not yet read by the vehicle
IN_FLIGHT_BYTES = 128 * 1024  # payload + 1 KiB each: well inside even a 212992-byte default SO_RCVBUF


def udp_drops(port: int) -> int | None:
    """The kernel's drop count of the 127.0.0.1:port UDP socket (/proc/net/udp), None where unreadable."""
    try:
        with open("/proc/net/udp") as f:
            lines = f.readlines()[1:]
    except OSError:
        return None
    for ln in lines:
        cols = ln.split()
        if len(cols) >= 13 and cols[1] == f"0100007F:{port:04X}":
            return int(cols[12])
    return None


def recv_until(sock: socket.socket, pred: Callable, timeout: float) -> object | None:
    """The first message decoded from datagrams on `sock` with pred(msg) true, within `timeout` s; else None."""
    mav = M.MAVLink(None)
    mav.robust_parsing = True
    sock.settimeout(0.05)
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        try:
            data, _ = sock.recvfrom(65535)
        except socket.timeout:
            continue
        for m in mav.parse_buffer(data) or []:
            if m.get_type() != "BAD_DATA" and pred(m):
                return m
    return None


def drain(sock: socket.socket) -> None:
    """Drop whatever is queued on `sock` (bounded: at most 10^5 datagrams)."""
    sock.settimeout(0.0)
    for _ in range(100_000):
        try:
            sock.recvfrom(65535)
        except OSError:
            break


def wait_read(v: TwinVehicle, count: int, timeout: float) -> bool:
    """Wait until the twin has read `count` datagrams in all, at most `timeout` s."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end and v.counters.datagrams < count:
        time.sleep(0.01)
    return v.counters.datagrams >= count


def run_garbage(n: int, seed: int) -> tuple[GarbageStats, float]:
    """Send n garbage datagrams to a twin paced to its reading; check it all; returns the stats and wall [s]."""
    port = free_udp_port()
    v = make_twin(port, speedup=2.0)
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the twin streams here (its API target)
    rx.bind(("127.0.0.1", port))
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        th = v.start()
        # flood only a vehicle that runs: a cold numba cache compiles the core first
        assert recv_until(rx, lambda m: m.get_type() == "HEARTBEAT", 60.0) is not None, "twin not up"
        stats = GarbageStats()
        sizes: deque[int] = deque()
        in_bytes, sent = 0, 0
        read0 = v.counters.datagrams
        t0 = time.monotonic()
        stall_deadline = t0 + 30.0
        for _, data in garbage_datagrams(n, seed, stats):
            cost = len(data) + 1024
            while True:
                in_flight = sent - (v.counters.datagrams - read0)
                while len(sizes) > in_flight:
                    in_bytes -= sizes.popleft()
                if not sizes or (len(sizes) < IN_FLIGHT_DATAGRAMS and in_bytes + cost <= IN_FLIGHT_BYTES):
                    stall_deadline = time.monotonic() + 30.0
                    break
                assert th.is_alive(), f"the twin's thread ended after {sent} datagrams"
                assert time.monotonic() < stall_deadline, f"the twin read nothing for 30 s ({sent} sent)"
                time.sleep(0.0002)
            tx.sendto(data, v.address)
            sizes.append(cost)
            in_bytes += cost
            sent += 1
        assert wait_read(v, read0 + sent, 30.0), (v.counters, sent)
        wall = time.monotonic() - t0
        c = v.counters
        drops = udp_drops(v.address[1])
        assert th.is_alive()
        assert c.datagrams - read0 == sent == n, f"read {c.datagrams - read0} of {sent}, kernel drops {drops}"
        assert drops in (None, 0)
        assert c.handler_errors == 0
        assert c.bad > n // 4  # undecodable bytes in most datagrams
        assert sum(c.by_type.values()) == c.messages
        assert not any(k.startswith("UNKNOWN_") for k in c.by_type)  # noise with an unknown id is bad, not heard
        assert len(c.by_type) <= 40  # the dialect's types the noise happened to hit, not one per random id
        # each clean HEARTBEAT at the start of an oversize datagram decoded; a mutated one passes CRC-16 ~2^-16
        assert stats.clean <= c.by_type.get("HEARTBEAT", 0) <= stats.clean + max(3, n // 100_000)
        logger.info("%d datagrams %s (largest %d B, %d clean HEARTBEATs) in %.1f s: %.0f/s; twin read %d, "
                    "%d messages (%d HEARTBEAT, %d types), %d bad, kernel drops %s", n, stats.datagrams,
                    stats.largest, stats.clean, wall, n / wall, c.datagrams - read0, c.messages,
                    c.by_type.get("HEARTBEAT", 0), len(c.by_type), c.bad, drops)
        # still answers, on the address each request came from: a parameter read and a command
        drain(rx)
        mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        probe.sendto(mav.param_request_read_encode(1, 1, b"NAV_ACC_RAD", -1).pack(mav), v.address)
        pv = recv_until(probe, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "NAV_ACC_RAD", 5.0)
        assert pv is not None, "no PARAM_VALUE after the garbage"
        probe.sendto(mav.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                             M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0).pack(mav),
                     v.address)
        ack = recv_until(probe, lambda m: m.get_type() == "COMMAND_ACK"
                         and m.command == M.MAV_CMD_REQUEST_MESSAGE, 5.0)
        assert ack is not None and ack.result == 0, ack
        assert recv_until(rx, lambda m: m.get_type() == "HEARTBEAT", 5.0) is not None, "streams stopped"
        assert th.is_alive()
        return stats, wall
    finally:
        v.close()
        tx.close()
        rx.close()
        probe.close()


@pytest.mark.timeout(240)
def test_garbage_datagrams():
    stats, wall = run_garbage(12_000, seed=12)
    assert all(stats.datagrams.values()) and stats.largest > 8192
    print(f"1.2e4 garbage datagrams in {wall:.1f} s")


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_a_million_garbage_datagrams():
    stats, wall = run_garbage(1_000_000, seed=1_000_000)
    assert stats.total == 1_000_000 and stats.clean > 10_000
    print(f"10^6 garbage datagrams in {wall:.1f} s ({1e6 / wall:.0f}/s): {stats.datagrams}, "
          f"{sum(stats.bytes.values()) / 1e6:.0f} MB, largest {stats.largest} B")
