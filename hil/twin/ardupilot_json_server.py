"""The UDP lockstep loop between ArduPilot SITL (`--model JSON:<ip>`) and the twin vehicle.

SITL sends one servo packet per physics frame to port 9002 and blocks until a JSON state line comes back; the
physics advances only when a packet arrives. Per datagram (`ArduPilotJsonServer.handle`, socket-free):
malformed (bad magic, wrong size, frame_rate 0) -> counted, logged, no reply (SITL re-sends after 1 s);
frame_count == last (a resend) -> the last reply again, physics not stepped; frame_count < last (SITL restarted)
-> a fresh vehicle from the factory, then stepped; otherwise (next, or a jump = lost packets, counted) -> one
frame of 1 / frame_rate, reply. Replies go to the sender's address. `serve` runs until `stop()` (the CLI wires
SIGINT / SIGTERM to it), an optional packet count or an idle timeout.
"""

from __future__ import annotations

import logging
import socket
import time
from dataclasses import dataclass, field
from typing import Callable

from hil.twin.ardupilot_json_physics import ArduPilotJsonPhysics
from hil.twin.ardupilot_json_protocol import RESEND, RESTART, FrameCounter, encode_state_line, parse_servo_packet

logger = logging.getLogger(__name__)

RECV_POLL_S = 0.2  # socket timeout between stop-flag checks [s]
MAX_DATAGRAM = 2048  # bytes; servo packets are 40 or 72


@dataclass
class ServerCounters:
    """What the loop has seen and done (counts [-])."""

    datagrams: int = 0
    bad_packets: int = 0
    bad_reasons: dict[str, int] = field(default_factory=dict)
    steps: int = 0
    replies: int = 0
    resends: int = 0
    frames_lost: int = 0
    restarts: int = 0
    encode_errors: int = 0


class ArduPilotJsonServer:
    """Lockstep JSON physics server on a UDP socket (bound at construction; loopback by default)."""

    def __init__(self, make_physics: Callable[[], ArduPilotJsonPhysics], host: str = "127.0.0.1",
                 port: int = 9002) -> None:
        self.make_physics = make_physics
        self.physics = make_physics()
        self.frames = FrameCounter()
        self.counters = ServerCounters()
        self._last_reply: bytes | None = None
        self._stop = False
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, int(port)))
        self.sock.settimeout(RECV_POLL_S)
        self.address = self.sock.getsockname()
        logger.info("ArduPilot JSON physics listening on %s:%d", *self.address)

    def handle(self, data: bytes) -> bytes | None:
        """The reply datagram to one received datagram, or None (malformed or unencodable: nothing sent)."""
        c = self.counters
        c.datagrams += 1
        pkt = parse_servo_packet(data)
        if not pkt.ok:
            c.bad_packets += 1
            reason = pkt.error.split(":")[0]
            c.bad_reasons[reason] = c.bad_reasons.get(reason, 0) + 1
            if c.bad_packets <= 5 or c.bad_packets % 1000 == 0:
                logger.warning("ignored datagram #%d: %s", c.bad_packets, pkt.error)
            return None
        lost_before = self.frames.frames_lost
        kind = self.frames.classify(pkt.frame_count)
        if kind == RESEND and self._last_reply is not None:
            c.resends += 1
            return self._last_reply
        if kind == RESTART:
            c.restarts += 1
            logger.info("frame_count went back to %d: SITL restarted, fresh vehicle", pkt.frame_count)
            self.physics = self.make_physics()
        if self.frames.frames_lost != lost_before:
            c.frames_lost = self.frames.frames_lost
            logger.debug("lost %d frames before %d", self.frames.frames_lost - lost_before, pkt.frame_count)
        self.physics.step(pkt.pwm, pkt.frame_rate)
        c.steps += 1
        try:
            reply = encode_state_line(self.physics.state())
        except ValueError as exc:
            c.encode_errors += 1
            logger.error("state not sent at frame %d: %s", pkt.frame_count, exc)
            return None
        self._last_reply = reply
        return reply

    def serve(self, max_datagrams: int | None = None, idle_timeout_s: float | None = None) -> ServerCounters:
        """Receive, step, reply until stop(), max_datagrams received, or idle_timeout_s [s] without a datagram."""
        last_rx = time.monotonic()
        while not self._stop:
            if max_datagrams is not None and self.counters.datagrams >= max_datagrams:
                break
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except socket.timeout:
                if idle_timeout_s is not None and time.monotonic() - last_rx > idle_timeout_s:
                    logger.info("no datagram for %.1f s, stopping", idle_timeout_s)
                    break
                continue
            except OSError as exc:
                if self._stop:
                    break
                raise exc
            last_rx = time.monotonic()
            reply = self.handle(data)
            if reply is not None:
                self.counters.replies += 1  # counted first: the peer may read the counters once it has the reply
                self.sock.sendto(reply, addr)
        return self.counters

    def stop(self) -> None:
        """Ask `serve` to return (safe from a signal handler); it does within RECV_POLL_S."""
        self._stop = True

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()

    def __enter__(self) -> "ArduPilotJsonServer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
