"""Byte layout of the radar serial protocol, version 1 (hil/PROTOCOL.md): message types, encoder, body decoder.

Every frame: 20-byte common header (sync word, version, type, sequence number, body length, header CRC-32),
the body, then a CRC-32 of everything before it. All integers and floats little-endian; CRC-32 is zlib's
(IEEE 802.3, reflected polynomial 0xEDB88320, init and final xor 0xFFFFFFFF) and is sent little-endian.
`encode(msg, seq)` makes a frame; `decode_body(type, seq, body)` turns a checked body back into a message
(the stream parser finds, checks and splits frames).
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from enum import IntEnum
from typing import Union

import numpy as np

from hil.radar.settings import RadarSettings, SampleFormat

SYNC = b"\xA5\x5AGR"  # sync word: A5 5A 47 52
VERSION = 1
SEQ_MODULUS = 1 << 32  # sequence numbers are u32 and wrap 0xFFFFFFFF -> 0
NO_REQUEST = 0xFFFF_FFFF  # request_seq of an unsolicited STATUS_REPORT

# sync[4] version u8, type u8, reserved u16 (0), seq u32, body_len u32 | header_crc u32 (CRC-32 of bytes 0..15)
HEADER = struct.Struct("<4sBBHII")
HEADER_CRC = struct.Struct("<I")
HEADER_SIZE = HEADER.size + HEADER_CRC.size  # 20
TRAILER_SIZE = 4  # frame CRC-32 over bytes 0 .. HEADER_SIZE + body_len - 1
OVERHEAD = HEADER_SIZE + TRAILER_SIZE  # bytes per frame besides the body

# A-scan body: timestamp_us u64, cycle u32, step u16, steps_per_cycle u16, tx u8, rx u8, format u8, reserved u8,
# n_samples u32, sample_interval_ps f64, time_zero_ps f64, then n_samples samples
ASCAN = struct.Struct("<QIHHBBBBIdd")
# settings block: n_samples u32, cycle_period_us u32, sample_interval_ps f64, time_zero_ps f64, format u8,
# channels_per_step u8, n_channels u16, then n_channels x (tx u8, rx u8)
SETTINGS = struct.Struct("<IIddBBH")
# status report head: request_seq u32, state u8, reserved u8, reserved u16, radar_time_us u64,
# cycles u32, frames_sent u32, frames_dropped u32, rx_errors u32, then the settings block
STATUS = struct.Struct("<IBBHQIIII")
# ACK / NAK body: acked_seq u32, acked_type u8, reason u8, reserved u16
REPLY = struct.Struct("<IBBH")


class MsgType(IntEnum):
    """Message type byte (offset 5 of the common header)."""

    ASCAN = 0x01  # device -> host: one A-scan of one channel
    START = 0x10  # host -> device: start the switching cycle
    STOP = 0x11  # host -> device: stop after the current frame
    CONFIGURE = 0x12  # host -> device: settings (only while stopped)
    STATUS_REQUEST = 0x13  # host -> device
    STATUS_REPORT = 0x14  # device -> host, after the ACK of a STATUS_REQUEST
    ACK = 0x20  # device -> host
    NAK = 0x21  # device -> host


class Reason(IntEnum):
    """Reason code of an ACK (always OK) or NAK."""

    OK = 0
    UNKNOWN_TYPE = 1  # a message type the device does not know
    MALFORMED = 2  # body length or a reserved field wrong for the type
    BAD_PARAMETER = 3  # a setting out of range or not supported by this radar
    BUSY = 4  # CONFIGURE while streaming
    LINK_TOO_SLOW = 5  # the configured frame rate does not fit the serial link
    UNSUPPORTED_FORMAT = 6  # sample format not offered by this radar
    INTERNAL = 7  # device fault


class DeviceState(IntEnum):
    """Radar state in a STATUS_REPORT."""

    IDLE = 0
    STREAMING = 1
    FAULT = 2


class ProtocolError(ValueError):
    """A body that does not match its message type (the frame's CRC was right: the sender is wrong)."""


@dataclass(eq=False)
class AScanFrame:
    """One A-scan of channel (tx, rx) recorded in `step` of switching cycle `cycle` at radar time [us]."""

    timestamp_us: int  # trigger time of the step on the radar's free-running clock [us]
    cycle: int  # switching-cycle counter (u32, wraps)
    step: int  # step within the cycle, 0-based
    steps_per_cycle: int
    tx: int  # 0-based TX index
    rx: int  # 0-based RX index
    samples: np.ndarray  # [n_samples] in the frame's sample format
    sample_interval_ps: float = 50.0  # [ps]
    time_zero_ps: float = 0.0  # time of sample 0 after the trigger [ps]
    seq: int = 0

    @property
    def sample_format(self) -> SampleFormat:
        """Wire format of `samples` (from its dtype)."""
        return _format_of(self.samples.dtype)


@dataclass(frozen=True)
class Start:
    """Start streaming A-scans with the current settings (idempotent)."""

    seq: int = 0


@dataclass(frozen=True)
class Stop:
    """Stop streaming (idempotent)."""

    seq: int = 0


@dataclass(frozen=True)
class Configure:
    """Replace the acquisition settings (the device NAKs BUSY while streaming)."""

    settings: RadarSettings
    seq: int = 0


@dataclass(frozen=True)
class StatusRequest:
    """Ask for a STATUS_REPORT."""

    seq: int = 0


@dataclass(frozen=True)
class StatusReport:
    """Device state, radar clock [us], counters and current settings; `request_seq` answers a STATUS_REQUEST."""

    request_seq: int
    state: DeviceState
    radar_time_us: int
    cycles: int  # switching cycles completed since power-up
    frames_sent: int  # A-scan frames sent since power-up
    frames_dropped: int  # A-scans not sent because the link could not keep up
    rx_errors: int  # host frames the device rejected (CRC, malformed)
    settings: RadarSettings
    seq: int = 0


@dataclass(frozen=True)
class Ack:
    """Positive acknowledgement of the control message `acked_seq` of type `acked_type`."""

    acked_seq: int
    acked_type: int
    reason: int = Reason.OK
    seq: int = 0


@dataclass(frozen=True)
class Nak:
    """Refusal of the control message `acked_seq` of type `acked_type`, with a `Reason` code."""

    acked_seq: int
    acked_type: int
    reason: int
    seq: int = 0


@dataclass(frozen=True)
class UnknownMessage:
    """A frame with a valid CRC but a type this code does not know (kept so a device can NAK it)."""

    msg_type: int
    body: bytes
    seq: int = 0


@dataclass(frozen=True)
class MalformedMessage:
    """A frame with a valid CRC whose body does not fit its type (kept so a device can NAK it)."""

    msg_type: int
    error: str
    seq: int = 0


Message = Union[AScanFrame, Start, Stop, Configure, StatusRequest, StatusReport, Ack, Nak, UnknownMessage,
                MalformedMessage]
CONTROL_TYPES = (MsgType.START, MsgType.STOP, MsgType.CONFIGURE, MsgType.STATUS_REQUEST)


def _format_of(dtype: np.dtype) -> SampleFormat:
    kind = np.dtype(dtype)
    for f in SampleFormat:
        if kind.kind == f.dtype.kind and kind.itemsize == f.dtype.itemsize:
            return f
    raise ValueError(f"samples of dtype {kind} have no wire format (int16, int32 or float32)")


def crc32(data: bytes | bytearray | memoryview) -> int:
    """CRC-32 (zlib, IEEE 802.3) of `data` as an unsigned 32-bit integer."""
    return zlib.crc32(data) & 0xFFFF_FFFF


def frame_size(n_samples: int, sample_format: SampleFormat = SampleFormat.INT16) -> int:
    """Bytes on the wire of one A-scan frame of `n_samples` samples [B]."""
    return OVERHEAD + ASCAN.size + n_samples * SampleFormat(sample_format).size


def _settings_bytes(s: RadarSettings) -> bytes:
    head = SETTINGS.pack(s.n_samples, s.cycle_period_us, float(s.sample_interval_ps), float(s.time_zero_ps),
                         int(s.sample_format), s.channels_per_step, len(s.channels))
    return head + bytes(v for ch in s.channels for v in ch)


def _settings_from(body: bytes | memoryview, off: int) -> tuple[RadarSettings, int]:
    if len(body) - off < SETTINGS.size:
        raise ProtocolError(f"settings block: {len(body) - off} bytes, expected >= {SETTINGS.size}")
    n, period, dt, t0, fmt, per_step, n_ch = SETTINGS.unpack_from(body, off)
    off += SETTINGS.size
    if len(body) - off != 2 * n_ch:
        raise ProtocolError(f"settings block: {len(body) - off} channel bytes for {n_ch} channels")
    try:
        fmt = SampleFormat(fmt)
    except ValueError:
        raise ProtocolError(f"unknown sample format {fmt}") from None
    raw = bytes(body[off:off + 2 * n_ch])
    channels = tuple((raw[2 * i], raw[2 * i + 1]) for i in range(n_ch))
    try:
        s = RadarSettings(n_samples=n, sample_format=fmt, cycle_period_us=period, channels=channels,
                          channels_per_step=per_step, sample_interval_ps=dt, time_zero_ps=t0)
    except ValueError as e:
        raise ProtocolError(str(e)) from None
    return s, off + 2 * n_ch


def encode_body(msg: Message) -> tuple[int, bytes]:
    """Type byte and body bytes of `msg` (hil/PROTOCOL.md tables)."""
    if isinstance(msg, AScanFrame):
        samples = np.ascontiguousarray(msg.samples)
        fmt = _format_of(samples.dtype)
        if samples.ndim != 1 or not 1 <= samples.size <= 65_535:
            raise ValueError(f"A-scan samples must be 1-D with 1..65535 samples, got shape {samples.shape}")
        head = ASCAN.pack(msg.timestamp_us, msg.cycle % SEQ_MODULUS, msg.step, msg.steps_per_cycle, msg.tx,
                          msg.rx, int(fmt), 0, samples.size, float(msg.sample_interval_ps),
                          float(msg.time_zero_ps))
        return MsgType.ASCAN, head + samples.astype(fmt.dtype, copy=False).tobytes()
    if isinstance(msg, Start):
        return MsgType.START, b""
    if isinstance(msg, Stop):
        return MsgType.STOP, b""
    if isinstance(msg, StatusRequest):
        return MsgType.STATUS_REQUEST, b""
    if isinstance(msg, Configure):
        return MsgType.CONFIGURE, _settings_bytes(msg.settings)
    if isinstance(msg, StatusReport):
        head = STATUS.pack(msg.request_seq, int(msg.state), 0, 0, msg.radar_time_us, msg.cycles % SEQ_MODULUS,
                           msg.frames_sent % SEQ_MODULUS, msg.frames_dropped % SEQ_MODULUS,
                           msg.rx_errors % SEQ_MODULUS)
        return MsgType.STATUS_REPORT, head + _settings_bytes(msg.settings)
    if isinstance(msg, (Ack, Nak)):
        t = MsgType.ACK if isinstance(msg, Ack) else MsgType.NAK
        return t, REPLY.pack(msg.acked_seq % SEQ_MODULUS, int(msg.acked_type), int(msg.reason), 0)
    if isinstance(msg, UnknownMessage):
        return msg.msg_type, msg.body
    raise TypeError(f"cannot encode {type(msg).__name__}")


def pack_frame(msg_type: int, seq: int, body: bytes, version: int = VERSION) -> bytes:
    """One frame on the wire: header (with header CRC), `body`, frame CRC-32 (little-endian)."""
    head = HEADER.pack(SYNC, version, int(msg_type), 0, seq % SEQ_MODULUS, len(body))
    head += HEADER_CRC.pack(crc32(head))
    frame = head + body
    return frame + crc32(frame).to_bytes(4, "little")


def encode(msg: Message, seq: int) -> bytes:
    """The frame of `msg` with sequence number `seq` (taken mod 2^32)."""
    msg_type, body = encode_body(msg)
    return pack_frame(msg_type, seq, body)


def decode_body(msg_type: int, seq: int, body: bytes | bytearray | memoryview) -> Message:
    """The message of a CRC-checked frame; unknown types -> UnknownMessage, bad bodies -> MalformedMessage.

    A-scan samples are a writable view of `body` when it is a bytearray (the parser passes a fresh copy),
    else of a copy of it.
    """
    if not isinstance(body, bytearray):
        body = bytearray(body)
    try:
        return _decode(msg_type, seq, body)
    except ProtocolError as e:
        return MalformedMessage(msg_type, str(e), seq)


def _expect_len(body, n: int, what: str) -> None:
    if len(body) != n:
        raise ProtocolError(f"{what}: body of {len(body)} bytes, expected {n}")


_ASCAN_TYPE = int(MsgType.ASCAN)
_WIRE_DTYPES = {int(f): f.dtype for f in SampleFormat}


def _decode(msg_type: int, seq: int, body) -> Message:
    if msg_type == _ASCAN_TYPE:  # the hot path: plain ints and a dict, no enum construction
        if len(body) < ASCAN.size:
            raise ProtocolError(f"ASCAN: body of {len(body)} bytes, expected >= {ASCAN.size}")
        ts, cycle, step, n_steps, tx, rx, fmt, _res, n, dt, t0 = ASCAN.unpack_from(body, 0)
        dtype = _WIRE_DTYPES.get(fmt)
        if dtype is None:
            raise ProtocolError(f"ASCAN: unknown sample format {fmt}")
        _expect_len(body, ASCAN.size + n * dtype.itemsize, f"ASCAN of {n} {SampleFormat(fmt).name} samples")
        samples = np.frombuffer(body, dtype=dtype, count=n, offset=ASCAN.size)
        return AScanFrame(ts, cycle, step, n_steps, tx, rx, samples, dt, t0, seq)
    if msg_type in (MsgType.START, MsgType.STOP, MsgType.STATUS_REQUEST):
        _expect_len(body, 0, MsgType(msg_type).name)
        return {MsgType.START: Start, MsgType.STOP: Stop, MsgType.STATUS_REQUEST: StatusRequest}[msg_type](seq)
    if msg_type == MsgType.CONFIGURE:
        settings, _ = _settings_from(body, 0)
        return Configure(settings, seq)
    if msg_type == MsgType.STATUS_REPORT:
        if len(body) < STATUS.size:
            raise ProtocolError(f"STATUS_REPORT: body of {len(body)} bytes, expected >= {STATUS.size}")
        req, state, _r1, _r2, t_us, cycles, sent, dropped, rx_err = STATUS.unpack_from(body, 0)
        try:
            state = DeviceState(state)
        except ValueError:
            raise ProtocolError(f"STATUS_REPORT: unknown state {state}") from None
        settings, _ = _settings_from(body, STATUS.size)
        return StatusReport(req, state, t_us, cycles, sent, dropped, rx_err, settings, seq)
    if msg_type in (MsgType.ACK, MsgType.NAK):
        _expect_len(body, REPLY.size, MsgType(msg_type).name)
        acked, acked_type, reason, _res = REPLY.unpack(body)
        cls = Ack if msg_type == MsgType.ACK else Nak
        return cls(acked, acked_type, reason, seq)
    return UnknownMessage(msg_type, bytes(body), seq)
