"""MAVLink 2 signing on the twin vehicle: a client with the key is answered and its commands obeyed; unsigned
and wrongly signed commands are rejected, counted and never obeyed; everything the twin sends is signed."""

from __future__ import annotations

import socket
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from hil.mavlink.signing import configure_signing
from tests.twin_helpers import make_twin
from tests.udp_ports import free_udp_port

M = mavlink2
KEY = bytes(range(32))
pytestmark = pytest.mark.timeout(120)


class Gcs:
    """A ground station on 127.0.0.1:port, signing with `key` (None: unsigned)."""

    def __init__(self, port: int, vehicle_addr: tuple, key: bytes | None, sysid: int = 255) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.mav = M.MAVLink(None, srcSystem=sysid, srcComponent=190)
        self.mav.robust_parsing = True
        self.counters = configure_signing(self.mav, key, link_id=1) if key else None
        self.addr = vehicle_addr
        self.signed_in = self.unsigned_in = 0

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.addr)

    def recv(self, mtype: str, timeout: float, cond=lambda m: True):
        """First `mtype` message satisfying cond within timeout [s]; counts signed / unsigned packets seen."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            try:
                data, _ = self.sock.recvfrom(65535)
            except socket.timeout:
                continue
            if data[:1] == b"\xfd":
                signed = bool(data[2] & M.MAVLINK_IFLAG_SIGNED)
                self.signed_in += signed
                self.unsigned_in += not signed
            for m in self.mav.parse_buffer(data) or []:
                if m.get_type() == mtype and cond(m):
                    return m
        return None

    def arm(self):
        self.send(self.mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))


@pytest.fixture()
def signed_twin():
    port = free_udp_port()
    v = make_twin(port, speedup=4.0, signing_key=KEY)
    v.start()
    yield v, port
    v.close()


def test_signed_client_is_answered_and_everything_sent_is_signed(signed_twin):
    v, port = signed_twin
    g = Gcs(port, v.address, KEY)
    try:
        hb = g.recv("HEARTBEAT", 60.0)  # a cold numba cache compiles the core first
        assert hb is not None and g.unsigned_in == 0 and g.signed_in > 0
        assert g.counters.good_signature > 0 and g.counters.rejected == 0
        g.send(g.mav.param_request_read_encode(1, 1, b"NAV_ACC_RAD", -1))
        assert g.recv("PARAM_VALUE", 3.0, lambda m: m.param_id == "NAV_ACC_RAD") is not None
        g.arm()
        ack = g.recv("COMMAND_ACK", 3.0, lambda m: m.command == M.MAV_CMD_COMPONENT_ARM_DISARM)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        assert v.signing_counters.rejected == 0
    finally:
        g.sock.close()


@pytest.mark.parametrize("key", [None, bytes(32)], ids=["unsigned", "wrong-key"])
def test_unsigned_or_wrongly_signed_commands_are_rejected_and_counted(signed_twin, key):
    v, port = signed_twin
    intruder = Gcs(port, v.address, key, sysid=254)
    try:
        for _ in range(5):
            intruder.arm()
            intruder.send(intruder.mav.param_set_encode(1, 1, b"NAV_ACC_RAD", 9.0, 9))
        assert intruder.recv("COMMAND_ACK", 1.5) is None  # never answered
        assert intruder.recv("PARAM_VALUE", 0.5) is None
        c = v.signing_counters
        deadline = time.monotonic() + 3.0
        while c.rejected < 10 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert c.rejected == 10
        assert (c.rejected_unsigned, c.rejected_bad_signature) == ((10, 0) if key is None else (0, 10))
        assert v.counters.by_type.get("COMMAND_LONG", 0) == 0 and v.counters.by_type.get("PARAM_SET", 0) == 0
        assert v.params.get("NAV_ACC_RAD") != 9.0 and not v.driver.armed
    finally:
        intruder.sock.close()
