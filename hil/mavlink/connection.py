"""Connection URLs as bench users write them, opened as MAVLink 2 pymavlink connections.

`serial:/dev/ttyACM0:921600` is parsed here into device + baud; every other URL (udpin:, udpout:, tcp:, ...)
goes to `pymavlink.mavutil.mavlink_connection` unchanged. The connection's parser is always the MAVLink 2
common dialect, whatever pymavlink's process-wide dialect is (no global state is changed).
"""

from __future__ import annotations

import logging
import socket
from dataclasses import dataclass

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

logger = logging.getLogger(__name__)

MAV = mavlink2  # the MAVLink 2 common dialect module: message classes and enums
DEFAULT_BAUD = 57600


@dataclass(frozen=True)
class ConnectionSpec:
    """A parsed URL: `device` for mavlink_connection and the serial `baud` [bit/s] (None for network links)."""

    url: str
    device: str
    baud: int | None = None

    @property
    def is_serial(self) -> bool:
        """True for a serial port."""
        return self.baud is not None


def parse_url(url: str) -> ConnectionSpec:
    """Parse a connection URL; `serial:DEVICE[:BAUD]` -> device + baud [bit/s], others passed through."""
    if not isinstance(url, str) or not url.strip():
        raise ValueError(f"empty connection URL: {url!r}")
    url = url.strip()
    if url.startswith("serial:"):
        rest = url[len("serial:"):]
        device, sep, baud_s = rest.rpartition(":")
        if not sep:
            device, baud_s = rest, ""
        if baud_s and not baud_s.isdigit():  # e.g. serial:COM3 has no baud, serial:/dev/x:abc is wrong
            raise ValueError(f"serial URL {url!r}: baud {baud_s!r} is not a positive integer")
        baud = int(baud_s) if baud_s else DEFAULT_BAUD
        if not device or baud <= 0:
            raise ValueError(f"serial URL {url!r}: expected serial:DEVICE:BAUD, e.g. serial:/dev/ttyACM0:921600")
        return ConnectionSpec(url, device, baud)
    known = ("udpin:", "udpout:", "udp:", "udpbcast:", "tcp:", "tcpin:", "uds:", "unix:", "mcast:", "ws:", "wss:",
             "wsserver:")
    if not url.startswith(known):
        raise ValueError(f"connection URL {url!r}: expected one of {', '.join(known)} or serial:DEVICE:BAUD")
    return ConnectionSpec(url, url, None)


def ensure_mavlink2(conn: mavutil.mavfile) -> mavutil.mavfile:
    """Give `conn` a MAVLink 2 common-dialect parser/sender (keeps its callbacks); returns `conn`."""
    if isinstance(conn.mav, mavlink2.MAVLink):
        return conn
    old = conn.mav
    mav = mavlink2.MAVLink(conn, srcSystem=conn.source_system, srcComponent=conn.source_component)
    mav.robust_parsing = True
    mav.callback, mav.callback_args, mav.callback_kwargs = old.callback, old.callback_args, old.callback_kwargs
    mav.send_callback = old.send_callback
    mav.send_callback_args, mav.send_callback_kwargs = old.send_callback_args, old.send_callback_kwargs
    conn.mav = mav
    conn.WIRE_PROTOCOL_VERSION = "2.0"
    conn.first_byte = False  # no auto-switch that would replace mav (and drop its signing state)
    return conn


def open_connection(url: str, *, source_system: int = 255, source_component: int = 190) -> mavutil.mavfile:
    """Open `url` as a MAVLink 2 connection sending as (source_system, source_component)."""
    spec = parse_url(url)
    if spec.is_serial:
        conn = mavutil.mavlink_connection(spec.device, baud=spec.baud, source_system=source_system,
                                          source_component=source_component)
    else:
        conn = mavutil.mavlink_connection(spec.device, source_system=source_system,
                                          source_component=source_component)
    logger.info("opened %s as %d/%d", url, source_system, source_component)
    return ensure_mavlink2(conn)


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing is bound to right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
