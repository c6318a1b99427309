"""MAVLink 2 signing: key files, signed both sides, unsigned third party and wrong key rejected and counted."""

import os
import socket
import stat
import time

import pytest

from hil_fake_vehicle import Bench
from hil.mavlink.connection import MAV, open_connection
from hil.mavlink.link import SigningConfig
from hil.mavlink.signing import SigningKeyError, configure_signing, create_key_file, load_key_file


def test_key_file(tmp_path):
    p = tmp_path / "bench.key"
    key = create_key_file(p)
    assert len(key) == 32 and load_key_file(p) == key and stat.S_IMODE(os.stat(p).st_mode) == 0o600
    (tmp_path / "short.key").write_bytes(b"x" * 31)
    with pytest.raises(SigningKeyError, match="31 bytes"):
        load_key_file(tmp_path / "short.key")
    with pytest.raises(FileExistsError):
        create_key_file(p)


def test_whitelist_refuses_commands():
    conn = open_connection("udpin:127.0.0.1:0")
    try:
        for bad in ({"COMMAND_LONG"}, {"HEARTBEAT"}, {"RADIO_STATUS", "MISSION_ITEM_INT"}):
            with pytest.raises(ValueError, match="refusing"):
                configure_signing(conn, b"k" * 32, unsigned_whitelist=bad)
        with pytest.raises(SigningKeyError):
            configure_signing(conn, b"short")
    finally:
        conn.close()


def _inject(port: int, key: bytes | None, msg, sysid: int = 250) -> None:
    """Send one message from a third party (optionally signed with `key`) to 127.0.0.1:port."""
    mav = MAV.MAVLink(None, srcSystem=sysid, srcComponent=190)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing, mav.signing.link_id = key, True, 3
        mav.signing.timestamp = int((time.time() - 1420070400) * 1e5)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.sendto(msg.pack(mav), ("127.0.0.1", port))
    s.close()


def test_signed_both_sides_and_rejections():
    key = os.urandom(32)
    with Bench(link_kw={"signing": SigningConfig(key)}, vehicle_kw={"key": key}) as b:
        assert b.link.wait_for("GPS_RAW_INT", timeout=2).get_signed()
        assert b.link.signing_counters.good_signature > 0
        deadline = time.monotonic() + 3  # the vehicle accepts our signed heartbeats
        while time.monotonic() < deadline and not any(m.get_type() == "HEARTBEAT" for m in b.vehicle.received):
            time.sleep(0.05)
        assert any(m.get_type() == "HEARTBEAT" and m.get_signed() for m in b.vehicle.received)
        vport = b.vehicle._conn.port.getsockname()[1]
        cmd = MAV.MAVLink_command_long_message(1, 1, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        _inject(vport, None, cmd)  # an unsigned arm command from a third party
        _inject(vport, os.urandom(32), cmd)  # signed with the wrong key
        _inject(b.port, None, MAV.MAVLink_radio_status_message(200, 190, 90, 80, 20, 0, 0))  # whitelisted
        _inject(b.port, None, MAV.MAVLink_statustext_message(2, b"forged"))
        deadline = time.monotonic() + 2
        vc, gc = b.vehicle.signing_counters, b.link.signing_counters
        while time.monotonic() < deadline and (vc.rejected < 2 or gc.rejected < 1 or not gc.admitted_unsigned):
            time.sleep(0.02)
        assert vc.rejected_unsigned == 1 and vc.rejected_bad_signature == 1 and vc.bad_signature == 1
        assert not any(m.get_type() == "COMMAND_LONG" for m in b.vehicle.received)
        assert gc.admitted_unsigned == {"RADIO_STATUS": 1} and gc.rejected_unsigned == 1
        assert b.link.wait_for("GLOBAL_POSITION_INT", timeout=2) is not None  # still flowing


def test_wrong_key_vehicle_rejected():
    b = Bench(link_kw={"signing": SigningConfig(os.urandom(32))}, vehicle_kw={"key": os.urandom(32)})
    b.link.start()
    b.vehicle.start()
    try:
        assert not b.link.wait_connected(1.0)  # nothing from a vehicle signing with another key gets through
        assert b.link.signing_counters.rejected_bad_signature > 5 and b.link.counters.vehicle_messages == 0
    finally:
        b.vehicle.stop()
        b.link.close()
