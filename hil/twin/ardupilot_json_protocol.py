"""ArduPilot SITL JSON interface, the wire format: servo packets in, JSON state lines out (no physics, no sockets).

Servo packet (ArduPilot `libraries/SITL/SIM_JSON.h`, `examples/JSON/readme.md`), little-endian, one UDP datagram:
    uint16 magic       18458 for 16 channels, 29569 for 32 channels (SERVO_32_ENABLE = 1)
    uint16 frame_rate  [Hz], the time step the physics should take (SIM_RATE_HZ)
    uint32 frame_count increments per packet; the same count again = a resend; a smaller one = SITL restarted
    uint16 pwm[16|32]  [us], typically 1000..2000
`parse_servo_packet` never raises: a malformed datagram comes back as a `ServoPacket` with `error` set.

State reply: one JSON object per line. SITL's parser (`SIM_JSON.cpp::parse_sensors`) is not a JSON parser: it
finds each key with strstr, skips `":` right after the key and reads vectors with sscanf("[%f, %f, %f]"), so
the separators must be compact (a space after the colon breaks the vector reads), and it only parses a line
that has a newline *before* it as well as after it (the first reply is otherwise dropped), so each reply is
sent as "\\n{...}\\n", as the readme asks ("preceded by and terminated with"). The field order does not matter
to SITL; we fix one (`KEY_ORDER`: velocity ahead of the attitude keys and the optional sensors) so replies are
reproducible byte for byte. NaN/inf never go on the wire: a non-finite mandatory field raises, a non-finite
optional one (a rangefinder dropout) is left out, which SITL reads as "no new reading".
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from typing import Sequence

MAGIC_16 = 18458
MAGIC_32 = 29569
_HEADER = struct.Struct("<HHI")
_PWM_16 = struct.Struct("<16H")
_PWM_32 = struct.Struct("<32H")
PACKET_SIZE_16 = _HEADER.size + _PWM_16.size  # 40 bytes
PACKET_SIZE_32 = _HEADER.size + _PWM_32.size  # 72 bytes

# mandatory keys first, then the optional ones this encoder knows; velocity ahead of the attitude keys
KEY_ORDER = ("timestamp", "imu", "position", "velocity", "attitude", "quaternion",
             "rng_1", "rng_2", "rng_3", "rng_4", "rng_5", "rng_6", "airspeed", "windvane")


class ServoPacketError(ValueError):
    """A datagram that is not a valid ArduPilot servo packet."""


@dataclass(frozen=True)
class ServoPacket:
    """One decoded servo packet; `error` is None when valid (then pwm has 16 or 32 entries [us])."""

    magic: int
    frame_rate: int  # [Hz]
    frame_count: int
    pwm: tuple[int, ...]  # [us]
    error: str | None = None

    @property
    def ok(self) -> bool:
        """True for a valid packet."""
        return self.error is None

    @property
    def dt(self) -> float:
        """Time step the packet asks for [s] (1 / frame_rate); nan for an invalid packet."""
        return 1.0 / self.frame_rate if self.ok else math.nan


def pack_servo_packet(frame_rate: int, frame_count: int, pwm: Sequence[int], *, channels: int | None = None) -> bytes:
    """Servo packet bytes as SITL sends them (frame_rate [Hz], pwm [us]; channels 16 or 32, default by len(pwm))."""
    n = channels if channels is not None else (16 if len(pwm) <= 16 else 32)
    if n not in (16, 32):
        raise ServoPacketError(f"channels must be 16 or 32, got {n}")
    if len(pwm) > n:
        raise ServoPacketError(f"{len(pwm)} pwm values do not fit in {n} channels")
    values = [int(p) for p in pwm] + [0] * (n - len(pwm))
    magic = MAGIC_16 if n == 16 else MAGIC_32
    body = (_PWM_16 if n == 16 else _PWM_32).pack(*values)
    return _HEADER.pack(magic, int(frame_rate), int(frame_count)) + body


def parse_servo_packet(data: bytes) -> ServoPacket:
    """Decode one datagram; never raises: invalid packets carry `error`, "<category>: <detail>"."""
    if len(data) < _HEADER.size:
        return ServoPacket(0, 0, 0, (), error=f"short packet: {len(data)} bytes, need at least {_HEADER.size}")
    magic, frame_rate, frame_count = _HEADER.unpack_from(data, 0)
    if magic == MAGIC_16:
        size, body = PACKET_SIZE_16, _PWM_16
    elif magic == MAGIC_32:
        size, body = PACKET_SIZE_32, _PWM_32
    else:
        return ServoPacket(magic, frame_rate, frame_count, (),
                           error=f"bad magic: {magic} (expected {MAGIC_16} or {MAGIC_32})")
    if len(data) != size:
        return ServoPacket(magic, frame_rate, frame_count, (),
                           error=f"wrong size: {len(data)} bytes for magic {magic}, expected {size}")
    if frame_rate == 0:
        return ServoPacket(magic, frame_rate, frame_count, (), error="frame_rate 0: no time step to take")
    return ServoPacket(magic, frame_rate, frame_count, body.unpack_from(data, _HEADER.size))


# ---------------------------------------------------------------------------------------------------------------
# frame-count bookkeeping

FIRST, NEXT, RESEND, LOST, RESTART = "first", "next", "resend", "lost", "restart"


@dataclass
class FrameCounter:
    """Classifies each valid packet's frame_count against the last one and counts the cases."""

    last: int | None = None
    counts: dict[str, int] = field(default_factory=lambda: {FIRST: 0, NEXT: 0, RESEND: 0, LOST: 0, RESTART: 0})
    frames_lost: int = 0  # frames skipped over by the LOST jumps

    def classify(self, frame_count: int) -> str:
        """FIRST, NEXT (last + 1), RESEND (== last), LOST (jump > 1; frames_lost grows) or RESTART (< last)."""
        last = self.last
        if last is None:
            kind = FIRST
        elif frame_count == last:
            kind = RESEND
        elif frame_count == last + 1:
            kind = NEXT
        elif frame_count > last:
            kind = LOST
            self.frames_lost += frame_count - last - 1
        else:
            kind = RESTART
        self.counts[kind] += 1
        self.last = frame_count
        return kind


# ---------------------------------------------------------------------------------------------------------------
# JSON state encoder


@dataclass(frozen=True)
class JsonState:
    """What one reply carries (SI units, ArduPilot frames: body FRD, earth NED relative to the origin)."""

    timestamp: float  # physics time [s]
    gyro: tuple[float, float, float]  # body rates, FRD [rad/s]
    accel_body: tuple[float, float, float]  # specific force, FRD [m/s^2] (at rest level: (0, 0, -g))
    position: tuple[float, float, float]  # NED from the origin [m]
    velocity: tuple[float, float, float]  # NED [m/s]
    attitude: tuple[float, float, float]  # roll, pitch, yaw [rad] (ZYX, FRD in NED)
    quaternion: tuple[float, float, float, float]  # (w, x, y, z) FRD -> NED
    rangefinders: tuple[float, ...] = ()  # rng_1.. [m]; nan = no reading (left out)
    airspeed: float | None = None  # [m/s]
    windvane: tuple[float, float] | None = None  # apparent wind (direction [rad] cw from the nose, speed [m/s])


def _num(x: float, name: str, fmt: str) -> str:
    v = float(x)
    if not math.isfinite(v):
        raise ValueError(f"JSON state field {name} is not finite ({v}); refusing to send it")
    s = repr(v) if fmt == "r" else format(v, fmt)
    return "0" if s in ("0", "-0", "0.0", "-0.0") else s


def _vec(v: Sequence[float], n: int, name: str, fmt: str) -> str:
    if len(v) != n:
        raise ValueError(f"JSON state field {name} needs {n} values, got {len(v)}")
    return "[" + ",".join(_num(x, name, fmt) for x in v) + "]"


def encode_state(s: JsonState) -> str:
    """The JSON object of `s` (no newlines): KEY_ORDER, compact separators, doubles exact, floats to 9 digits."""
    f32 = ".9g"  # SITL reads these into float: 9 significant digits round-trip a float32
    parts = [f'"timestamp":{_num(s.timestamp, "timestamp", "r")}',
             f'"imu":{{"gyro":{_vec(s.gyro, 3, "gyro", f32)},"accel_body":{_vec(s.accel_body, 3, "accel_body", f32)}}}',
             f'"position":{_vec(s.position, 3, "position", "r")}',  # Vector3d on the SITL side
             f'"velocity":{_vec(s.velocity, 3, "velocity", f32)}',
             f'"attitude":{_vec(s.attitude, 3, "attitude", f32)}',
             f'"quaternion":{_vec(s.quaternion, 4, "quaternion", f32)}']
    if len(s.rangefinders) > 6:
        raise ValueError(f"SITL takes at most 6 rangefinders (rng_1..rng_6), got {len(s.rangefinders)}")
    for i, r in enumerate(s.rangefinders):
        if r is not None and math.isfinite(r):
            parts.append(f'"rng_{i + 1}":{_num(r, f"rng_{i + 1}", f32)}')
    if s.airspeed is not None and math.isfinite(s.airspeed):
        parts.append(f'"airspeed":{_num(s.airspeed, "airspeed", f32)}')
    if s.windvane is not None and all(math.isfinite(x) for x in s.windvane):
        d, v = s.windvane
        parts.append(f'"windvane":{{"direction":{_num(d, "windvane", f32)},"speed":{_num(v, "windvane", f32)}}}')
    return "{" + ",".join(parts) + "}"


def encode_state_line(s: JsonState) -> bytes:
    """The datagram SITL reads: b"\\n" + encode_state(s) + b"\\n" (ASCII)."""
    return ("\n" + encode_state(s) + "\n").encode("ascii")
