"""Byte layout of the radar serial protocol, version 2 (hil/PROTOCOL.md): message types, encoder, body decoder.

Every frame: 20-byte common header (sync word, version, type, sequence number, body length, header CRC-32),
the body, then a CRC-32 of everything before it. All integers and floats little-endian; CRC-32 is zlib's
(IEEE 802.3, reflected polynomial 0xEDB88320, init and final xor 0xFFFFFFFF) and is sent little-endian.
`encode(msg, seq)` makes a frame; `decode_body(type, seq, body)` turns a checked body back into a message
(the stream parser finds, checks and splits frames). Version 2 added each A-scan's sample kind and amplitude
scale (physical value = sample x scale, `AScanFrame.physical_samples()`) and the requested sample kind in the
settings block; `quantize` turns physical values into integer samples and the scale that restores them.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass
from enum import IntEnum
from typing import Union

import numpy as np

from hil.radar.settings import RadarSettings, SampleFormat, SampleKind

SYNC = b"\xA5\x5AGR"  # sync word: A5 5A 47 52
VERSION = 2  # 1: no sample kind or amplitude scale (superseded, frames of it are skipped as another version)
SEQ_MODULUS = 1 << 32  # sequence numbers are u32 and wrap 0xFFFFFFFF -> 0
NO_REQUEST = 0xFFFF_FFFF  # request_seq of an unsolicited STATUS_REPORT

# sync[4] version u8, type u8, reserved u16 (0), seq u32, body_len u32 | header_crc u32 (CRC-32 of bytes 0..15)
HEADER = struct.Struct("<4sBBHII")
HEADER_CRC = struct.Struct("<I")
HEADER_SIZE = HEADER.size + HEADER_CRC.size  # 20
TRAILER_SIZE = 4  # frame CRC-32 over bytes 0 .. HEADER_SIZE + body_len - 1
OVERHEAD = HEADER_SIZE + TRAILER_SIZE  # bytes per frame besides the body

# A-scan body: timestamp_us u64, cycle u32, step u16, steps_per_cycle u16, tx u8, rx u8, format u8, kind u8,
# n_samples u32, sample_interval_ps f64, time_zero_ps f64, amplitude_scale f32, reserved u32, then the samples
ASCAN = struct.Struct("<QIHHBBBBIddfI")
# settings block: n_samples u32, cycle_period_us u32, sample_interval_ps f64, time_zero_ps f64, format u8,
# channels_per_step u8, n_channels u16, kind u8, reserved u8, reserved u16, then n_channels x (tx u8, rx u8)
SETTINGS = struct.Struct("<IIddBBHBBH")
MAX_SAMPLES = 65_535  # samples per A-scan [-]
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
    UNSUPPORTED_FORMAT = 6  # sample format or sample kind not offered by this radar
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
    """One A-scan of channel (tx, rx), `step` of cycle `cycle` at radar time [us]; wire-format `samples`."""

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
    sample_kind: SampleKind = SampleKind.IMPULSE_RESPONSE  # impulse response or raw M-sequence samples
    amplitude_scale: float = 1.0  # physical amplitude of one sample unit (sent as float32, finite, > 0) [unit/-]

    @property
    def sample_format(self) -> SampleFormat:
        """Wire format of `samples` (from its dtype)."""
        return _format_of(self.samples.dtype)

    def physical_samples(self) -> np.ndarray:
        """The samples in physical units, samples x amplitude_scale, as a new float32 array (inf beyond it) [unit]."""
        with np.errstate(over="ignore", invalid="ignore"):  # inf / NaN samples stay inf / NaN
            return np.asarray(self.samples).astype(np.float32) * np.float32(self.amplitude_scale)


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


def _ascan_problem(step: int, steps_per_cycle: int, n_samples: int, sample_interval_ps: float,
                   time_zero_ps: float, amplitude_scale: float) -> str | None:
    """What makes these A-scan fields unsendable (hil/PROTOCOL.md ranges), or None."""
    if not 1 <= n_samples <= MAX_SAMPLES:
        return f"n_samples {n_samples} not in [1, {MAX_SAMPLES}]"
    if not 0 <= step < steps_per_cycle:
        return f"step {step} not in [0, steps_per_cycle {steps_per_cycle})"
    if not (math.isfinite(sample_interval_ps) and sample_interval_ps > 0):
        return f"sample_interval_ps {sample_interval_ps} must be finite and > 0"
    if not math.isfinite(time_zero_ps):
        return f"time_zero_ps {time_zero_ps} must be finite"
    if not (math.isfinite(amplitude_scale) and amplitude_scale > 0):
        return f"amplitude_scale {amplitude_scale} must be finite and > 0"
    return None


def as_float32(x: float) -> float:
    """`x` rounded to the nearest float32 (what an f32 field carries); inf beyond its range [same unit]."""
    with np.errstate(over="ignore"):
        return float(np.float32(x))


def quantize(values: np.ndarray, sample_format: SampleFormat = SampleFormat.INT16) -> tuple[np.ndarray, float]:
    """Samples in `sample_format` and the amplitude scale that maps them back to `values` [unit, unit/-].

    Integer formats use the full range symmetrically: scale = max |values| / (2^(bits - 1) - 1), rounded up to a
    float32, samples = round(values / scale), so |physical - values| <= scale / 2 (plus float32 rounding);
    all-zero values get scale 1. FLOAT32 keeps the values (rounded to float32) with scale 1.
    """
    fmt = SampleFormat(sample_format)
    x = np.asarray(values, dtype=np.float64)
    if not np.all(np.isfinite(x)):
        raise ValueError("cannot quantize non-finite values")
    if fmt is SampleFormat.FLOAT32:
        with np.errstate(over="ignore"):
            out = x.astype(fmt.dtype)
        if not np.all(np.isfinite(out)):
            raise ValueError("values beyond the float32 range")
        return out, 1.0
    full = float(np.iinfo(fmt.dtype).max)
    peak = float(np.max(np.abs(x))) if x.size else 0.0
    if peak == 0.0:
        return np.zeros(x.shape, fmt.dtype), 1.0
    scale32 = np.float32(as_float32(peak / full))
    if float(scale32) * full < peak:  # rounded down: one float32 step up, so no sample needs clipping
        scale32 = np.nextafter(scale32, np.float32(np.inf))
    scale = float(scale32)
    if not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"peak {peak:g} needs an amplitude scale beyond the float32 range")
    q = np.clip(np.rint(x / scale), -full, full)
    return q.astype(fmt.dtype), scale


def crc32(data: bytes | bytearray | memoryview) -> int:
    """CRC-32 (zlib, IEEE 802.3) of `data` as an unsigned 32-bit integer."""
    return zlib.crc32(data) & 0xFFFF_FFFF


def frame_size(n_samples: int, sample_format: SampleFormat = SampleFormat.INT16) -> int:
    """Bytes on the wire of one A-scan frame of `n_samples` samples [B]."""
    return OVERHEAD + ASCAN.size + n_samples * SampleFormat(sample_format).size


def _settings_bytes(s: RadarSettings) -> bytes:
    head = SETTINGS.pack(s.n_samples, s.cycle_period_us, float(s.sample_interval_ps), float(s.time_zero_ps),
                         int(s.sample_format), s.channels_per_step, len(s.channels), int(s.sample_kind), 0, 0)
    return head + bytes(v for ch in s.channels for v in ch)


def _settings_from(body: bytes | memoryview, off: int) -> tuple[RadarSettings, int]:
    if len(body) - off < SETTINGS.size:
        raise ProtocolError(f"settings block: {len(body) - off} bytes, expected >= {SETTINGS.size}")
    n, period, dt, t0, fmt, per_step, n_ch, kind, _r1, _r2 = SETTINGS.unpack_from(body, off)
    off += SETTINGS.size
    if len(body) - off != 2 * n_ch:
        raise ProtocolError(f"settings block: {len(body) - off} channel bytes for {n_ch} channels")
    try:
        fmt = SampleFormat(fmt)
    except ValueError:
        raise ProtocolError(f"unknown sample format {fmt}") from None
    try:
        kind = SampleKind(kind)
    except ValueError:
        raise ProtocolError(f"unknown sample kind {kind}") from None
    raw = bytes(body[off:off + 2 * n_ch])
    channels = tuple((raw[2 * i], raw[2 * i + 1]) for i in range(n_ch))
    try:
        s = RadarSettings(n_samples=n, sample_format=fmt, cycle_period_us=period, channels=channels,
                          channels_per_step=per_step, sample_interval_ps=dt, time_zero_ps=t0, sample_kind=kind)
    except ValueError as e:
        raise ProtocolError(str(e)) from None
    return s, off + 2 * n_ch


def encode_body(msg: Message) -> tuple[int, bytes]:
    """Type byte and body bytes of `msg` (hil/PROTOCOL.md tables)."""
    if isinstance(msg, AScanFrame):
        samples = np.ascontiguousarray(msg.samples)
        fmt = _format_of(samples.dtype)
        if samples.ndim != 1 or not 1 <= samples.size <= MAX_SAMPLES:
            raise ValueError(f"A-scan samples must be 1-D with 1..{MAX_SAMPLES} samples, got shape {samples.shape}")
        kind = SampleKind(msg.sample_kind)
        scale = as_float32(msg.amplitude_scale)
        dt, t0 = float(msg.sample_interval_ps), float(msg.time_zero_ps)
        problem = _ascan_problem(msg.step, msg.steps_per_cycle, samples.size, dt, t0, scale)
        if problem:
            raise ValueError(f"A-scan not sendable: {problem}")
        head = ASCAN.pack(msg.timestamp_us, msg.cycle % SEQ_MODULUS, msg.step, msg.steps_per_cycle, msg.tx,
                          msg.rx, int(fmt), int(kind), samples.size, dt, t0, scale, 0)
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
_KINDS = {int(k): k for k in SampleKind}


def _decode(msg_type: int, seq: int, body) -> Message:
    if msg_type == _ASCAN_TYPE:  # the hot path: plain ints and a dict, no enum construction
        if len(body) < ASCAN.size:
            raise ProtocolError(f"ASCAN: body of {len(body)} bytes, expected >= {ASCAN.size}")
        ts, cycle, step, n_steps, tx, rx, fmt, kind, n, dt, t0, scale, _res = ASCAN.unpack_from(body, 0)
        dtype = _WIRE_DTYPES.get(fmt)
        if dtype is None:
            raise ProtocolError(f"ASCAN: unknown sample format {fmt}")
        sample_kind = _KINDS.get(kind)
        if sample_kind is None:
            raise ProtocolError(f"ASCAN: unknown sample kind {kind}")
        _expect_len(body, ASCAN.size + n * dtype.itemsize, f"ASCAN of {n} {SampleFormat(fmt).name} samples")
        problem = _ascan_problem(step, n_steps, n, dt, t0, scale)
        if problem:
            raise ProtocolError(f"ASCAN: {problem}")
        samples = np.frombuffer(body, dtype=dtype, count=n, offset=ASCAN.size)
        return AScanFrame(ts, cycle, step, n_steps, tx, rx, samples, dt, t0, seq, sample_kind, scale)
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
