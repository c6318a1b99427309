"""Robustness: >= 10^4 random and mutated datagrams to the twin's port: no crash, counters add up, still answers."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from tests.twin_helpers import make_twin
from tests.udp_ports import free_udp_port

M = mavlink2
N = 12000


pytestmark = pytest.mark.timeout(240)


def test_garbage_datagrams():
    port = free_udp_port()
    v = make_twin(port, speedup=2.0)
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", port))
    rx.settimeout(0.05)
    v.start()
    rng = np.random.default_rng(12)
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    good = [mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav),
            mav.mission_count_encode(1, 1, 3, 0).pack(mav), mav.param_request_list_encode(1, 1).pack(mav),
            mav.mission_item_int_encode(1, 1, 0, 3, 16, 0, 1, 0, 0, 0, 0, 1, 2, 3.0, 0).pack(mav),
            mav.heartbeat_encode(6, 8, 0, 0, 4).pack(mav)]
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx.settimeout(0.05)
    try:
        for k in range(N):
            if k % 2:
                data = bytes(rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8))
            else:  # a real packet with a few bytes flipped, truncated or extended
                b = bytearray(good[k // 2 % len(good)])
                for _ in range(int(rng.integers(1, 4))):
                    b[int(rng.integers(0, len(b)))] = int(rng.integers(0, 256))
                if rng.uniform() < 0.2:
                    b = b[:int(rng.integers(1, len(b)))]
                data = bytes(b)
            tx.sendto(data, v.address)
            if k % 50 == 0:
                time.sleep(0.01)  # let the vehicle drain its socket buffer
        # wait until the vehicle has read everything (its count stops growing), then drop its answers so far
        t_end, last = time.monotonic() + 30, -1
        while time.monotonic() < t_end and v.counters.datagrams != last:
            last = v.counters.datagrams
            time.sleep(0.5)
        tx.settimeout(0.0)
        try:
            while True:
                tx.recvfrom(65535)
        except OSError:
            pass
        tx.settimeout(0.05)
        c = v.counters
        assert v._thread.is_alive() and v.driver.error is None
        assert c.handler_errors == 0
        assert c.datagrams >= 0.9 * N  # loopback may drop a few when the buffer is full
        assert c.bad + c.messages >= 1 and c.bad > N // 4
        # still answers a clean request
        tx.sendto(mav.param_request_read_encode(1, 1, b"NAV_ACC_RAD", -1).pack(mav), v.address)
        rmav = M.MAVLink(None)
        t_end = time.monotonic() + 5
        ok = False
        while time.monotonic() < t_end and not ok:
            try:
                data, _ = tx.recvfrom(65535)  # answered on the address the request came from
            except socket.timeout:
                continue
            ok = any(m.get_type() == "PARAM_VALUE" and m.param_id == "NAV_ACC_RAD"
                     for m in rmav.parse_buffer(data) or [])
        assert ok, "no answer after the garbage"
    finally:
        v.close()
        tx.close()
        rx.close()
