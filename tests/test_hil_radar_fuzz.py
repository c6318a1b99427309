"""Property-based fuzzing of the radar frame parser and codec (hypothesis, derandomized: the same inputs every run).

Each hypothesis property runs twice: 200-300 examples in the fast suite, 2,000-6,000 in the `slow` job
(`make test-slow`), which also runs the parser properties on 10^5 numpy-random inputs (fixed seed): 1.2 x 10^5
inputs in all. "Never block": feed() and expire() return for every input (the test timeout bounds them) and
hold at most max_body + 23 bytes. The parser's exact accounting, checked after every stream:

- bytes_in == bytes_in_frames + bytes_discarded + pending, and pending == 0 after expire();
- bytes_in_frames == the bytes of the frames with a valid CRC (any version), bytes_discarded == everything else;
- header_crc_errors + oversize + crc_errors + truncated == the sync words in the discarded bytes (each sync
  word the parser finds outside a valid frame is rejected exactly once: false sync, oversize, bad CRC, or
  abandoned by expire), and each of the four matches an independent oracle of the receiving rules;
- resyncs == the valid frames directly preceded by discarded bytes.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hil.radar.frame_format import (ASCAN, HEADER, HEADER_CRC, HEADER_SIZE, MAX_SAMPLES, OVERHEAD, REPLY,
                                    SETTINGS, STATUS, SYNC, VERSION, Ack, AScanFrame, Configure, DeviceState,
                                    MalformedMessage, MsgType, Nak, Start, StatusReport, StatusRequest, Stop,
                                    UnknownMessage, as_float32, crc32, decode_body, encode, encode_body,
                                    pack_frame, quantize)
from hil.radar.settings import RadarSettings, SampleFormat, SampleKind
from hil.radar.stream_parser import DEFAULT_MAX_BODY, StreamParser

pytestmark = pytest.mark.timeout(600)

# derandomized (inputs fixed by the test's source), no example database, no deadline: reproducible, not flaky
COMMON = dict(derandomize=True, database=None, deadline=None, print_blob=True,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                     HealthCheck.large_base_example])

U8 = st.integers(0, 0xFF)
U32, U64 = st.integers(0, 0xFFFF_FFFF), st.integers(0, 0xFFFF_FFFF_FFFF_FFFF)
FINITE = st.floats(allow_nan=False, allow_infinity=False)
POSITIVE = st.floats(min_value=0.0, exclude_min=True, allow_nan=False, allow_infinity=False)
SCALE32 = st.floats(min_value=0.0, exclude_min=True, max_value=float(np.finfo(np.float32).max), width=32)
UNKNOWN_TYPES = st.integers(0, 255).filter(lambda t: t not in {int(m) for m in MsgType})
FORMATS, KINDS = st.sampled_from(list(SampleFormat)), st.sampled_from(list(SampleKind))
REJECTIONS = ("header_crc_errors", "oversize", "crc_errors", "truncated")


def fuzz(fast: int, slow: int, **strategies):
    """The property as two tests: `fast` examples in the fast suite, `slow` in the slow job (marker `slow`)."""
    def make(fn):
        fast_test = settings(max_examples=fast, **COMMON)(given(**strategies)(fn))
        slow_test = pytest.mark.slow(settings(max_examples=slow, **COMMON)(given(**strategies)(fn)))
        return fast_test, slow_test
    return make


# --- strategies ------------------------------------------------------------------------------------------------
@st.composite
def ascans(draw, max_samples: int = 32) -> AScanFrame:
    """An A-scan with every field anywhere in its range; samples are random bytes in the drawn format."""
    fmt = draw(FORMATS)
    big = draw(st.integers(0, 15)) == 0  # one in 16: the array's 512 or the protocol's largest A-scan
    n = draw(st.sampled_from([512, MAX_SAMPLES])) if big else draw(st.integers(1, max_samples))
    rng = np.random.default_rng(draw(U32))
    samples = np.frombuffer(rng.integers(0, 256, n * fmt.size, dtype=np.uint8).tobytes(), fmt.dtype).copy()
    steps = draw(st.integers(1, 0xFFFF))
    return AScanFrame(draw(U64), draw(U32), draw(st.integers(0, steps - 1)), steps, draw(U8), draw(U8), samples,
                      draw(POSITIVE), draw(FINITE), 0, draw(KINDS), draw(SCALE32))


@st.composite
def radar_settings(draw) -> RadarSettings:
    """Valid settings: 1..3 channels per step, 1..4 steps, distinct (tx, rx) pairs (drawn as a random sample)."""
    per_step, n_steps = draw(st.integers(1, 3)), draw(st.integers(1, 4))
    pairs = np.random.default_rng(draw(U32)).choice(1 << 16, per_step * n_steps, replace=False)
    channels = [(int(c) >> 8, int(c) & 0xFF) for c in pairs]
    return RadarSettings(n_samples=draw(st.integers(1, MAX_SAMPLES)), sample_format=draw(FORMATS),
                         cycle_period_us=draw(st.integers(1, 0xFFFF_FFFF)), channels=tuple(channels),
                         channels_per_step=per_step, sample_interval_ps=draw(POSITIVE), time_zero_ps=draw(FINITE),
                         sample_kind=draw(KINDS))


MESSAGES = st.one_of(
    ascans(),
    st.sampled_from([Start(), Stop(), StatusRequest()]),
    st.builds(Configure, radar_settings()),
    st.builds(StatusReport, U32, st.sampled_from(list(DeviceState)), U64, U32, U32, U32, U32, radar_settings()),
    st.builds(Ack, U32, U8, U8),
    st.builds(Nak, U32, U8, U8),
    st.builds(UnknownMessage, UNKNOWN_TYPES, st.binary(max_size=48)),
)

# frames with a valid CRC that are not a deliverable message of this version: (type, body) always malformed
MALFORMED = st.one_of(
    st.tuples(st.sampled_from([MsgType.START, MsgType.STOP, MsgType.STATUS_REQUEST]), st.binary(min_size=1,
                                                                                                   max_size=16)),
    st.tuples(st.sampled_from([MsgType.ACK, MsgType.NAK]), st.binary(max_size=16).filter(lambda b: len(b) != 8)),
    st.tuples(st.just(MsgType.ASCAN), st.binary(max_size=ASCAN.size - 1)),
)
OTHER_VERSIONS = st.integers(0, 255).map(lambda v: 1 if v == VERSION else v)


def header(msg_type: int, seq: int, body_len: int, version: int = VERSION) -> bytes:
    """A frame header with a valid header CRC claiming `body_len` bytes [B] (no body follows)."""
    head = HEADER.pack(SYNC, version, msg_type, 0, seq, body_len)
    return head + HEADER_CRC.pack(crc32(head))


def flip(frame: bytes, bit: int) -> bytes:
    """`frame` with bit `bit` (0 = LSB of byte 0) inverted."""
    b = bytearray(frame)
    b[bit // 8] ^= 1 << (bit % 8)
    return bytes(b)


@st.composite
def garbage_atoms(draw) -> bytes:
    """One piece of line garbage: random bytes, sync words and prefixes, or the wreck of a frame."""
    kind = draw(st.sampled_from(["random", "sync", "prefix", "truncated", "flipped", "oversize", "claim"]))
    if kind == "random":
        return draw(st.binary(max_size=64))
    if kind == "sync":
        return SYNC
    if kind == "prefix":
        return SYNC[:draw(st.integers(1, 3))]
    if kind == "oversize":  # a valid header whose length the parser refuses
        return header(draw(U8), draw(U32), draw(st.integers(DEFAULT_MAX_BODY + 1, 0xFFFF_FFFF)))
    if kind == "claim":  # a valid header whose body never comes (waits until expire, or fails its CRC)
        return header(draw(U8), draw(U32), draw(st.integers(0, 200_000)))
    frame = encode(draw(MESSAGES), draw(U32))
    if kind == "truncated":  # plus a byte that differs from the missing one, so nothing after it can complete it
        k = draw(st.integers(1, len(frame) - 1))
        return frame[:k] + bytes([frame[k] ^ 0xFF])
    return flip(frame, draw(st.integers(0, 8 * len(frame) - 1)))


GAPS = st.lists(garbage_atoms(), max_size=4).map(b"".join)


@st.composite
def frame_items(draw) -> tuple[str, object]:
    """A valid frame to put on the line: ("msg", message) | ("malformed", (type, body)) | ("version", (v, body))."""
    kind = draw(st.sampled_from(["msg"] * 6 + ["malformed", "version"]))
    if kind == "msg":
        return kind, draw(MESSAGES)
    if kind == "malformed":
        return kind, draw(MALFORMED)
    return kind, (draw(OTHER_VERSIONS), draw(st.binary(max_size=32)))


def chunked(data: bytes, cuts: list[int]) -> list[bytes]:
    """`data` split at the sorted, deduplicated offsets `cuts` (taken mod len + 1)."""
    points = sorted({c % (len(data) + 1) for c in cuts} | {0, len(data)})
    return [data[a:b] for a, b in zip(points, points[1:])]


def feed_all(p: StreamParser, chunks: list[bytes]) -> list:
    """Feed every chunk, checking the accounting and the pending bound after each, then expire()."""
    out = []
    for chunk in chunks:
        got = p.feed(chunk)
        assert isinstance(got, list)
        out += got
        assert_accounting(p)
        assert p.pending <= p.max_body + OVERHEAD - 1
    out += p.expire()
    assert p.pending == 0
    assert_accounting(p)
    return out


def assert_accounting(p: StreamParser) -> None:
    c = p.counters
    assert c.bytes_in == c.bytes_in_frames + c.bytes_discarded + p.pending


def rejections(p: StreamParser) -> dict[str, int]:
    return {name: getattr(p.counters, name) for name in REJECTIONS}


def expected_rejections(data: bytes, spans: list[tuple[int, int]], max_body: int = DEFAULT_MAX_BODY) -> dict:
    """What the parser must reject for each sync word starting in the discarded `spans` [a, b) of `data`.

    The oracle of the receiving rules (hil/PROTOCOL.md), once the stream is expired: a sync word without a
    whole header behind it is truncated, a wrong header CRC a header CRC error, a length above max_body
    oversize, a frame running past the end truncated, anything else a frame CRC error.
    """
    out = dict.fromkeys(REJECTIONS, 0)
    for a, b in spans:
        i = data.find(SYNC, a)
        while 0 <= i < b:
            if i + HEADER_SIZE > len(data):
                out["truncated"] += 1
            elif crc32(data[i:i + HEADER.size]) != HEADER_CRC.unpack_from(data, i + HEADER.size)[0]:
                out["header_crc_errors"] += 1
            else:
                body_len = HEADER.unpack_from(data, i)[-1]
                if body_len > max_body:
                    out["oversize"] += 1
                elif i + HEADER_SIZE + body_len + 4 > len(data):
                    out["truncated"] += 1
                else:
                    out["crc_errors"] += 1
            i = data.find(SYNC, i + 1)
    return out


# --- properties ------------------------------------------------------------------------------------------------
def _arbitrary_bytes(data: bytes, cuts: list[int]) -> None:
    """Arbitrary bytes at any chunking: no exception, nothing delivered, every byte discarded, nothing held."""
    p = StreamParser()
    out = []
    for chunk in chunked(data, cuts):
        out += p.feed(chunk)
        assert_accounting(p)
        assert p.pending < HEADER_SIZE  # a sync prefix, or a false sync word waiting for its header
    out += p.expire()
    assert out == [] and p.pending == 0
    c = p.counters
    assert c.bytes_in == c.bytes_discarded == len(data) and c.bytes_in_frames == 0
    assert rejections(p) == expected_rejections(data, [(0, len(data))]) and c.resyncs == 0
    assert sum(rejections(p).values()) == data.count(SYNC)
    before = c.as_dict()
    assert p.expire() == [] and p.counters.as_dict() == before  # expire is idempotent


test_arbitrary_bytes_never_raise_nor_hold, test_arbitrary_bytes_never_raise_nor_hold_slow = fuzz(
    fast=300, slow=6_000,
    data=st.one_of(st.binary(max_size=4096),
                   st.lists(st.one_of(st.binary(max_size=40), st.just(SYNC), st.just(SYNC[:3])),
                            max_size=30).map(b"".join)),
    cuts=st.lists(st.integers(0, 1 << 16), max_size=12))(_arbitrary_bytes)


def _interleaved(items: list, gaps: list[bytes], first_seq: int, cuts: list[int]) -> None:
    """Valid frames with garbage between them, cut anywhere: every frame once, in order, counters exact."""
    gaps = (gaps + [b""] * (len(items) + 1))[:len(items) + 1]
    frames, expected, seq = [], [], first_seq
    n_ok = n_unknown = n_malformed = n_version = 0
    for kind, what in items:
        if kind == "version":  # skipped whole: not delivered, not in the sequence
            version, body = what
            frames.append(pack_frame(0x10, 0x5EED, body, version=version))
            n_version += 1
            continue
        if kind == "msg":
            frames.append(encode(what, seq))
            expected.append(("msg", frames[-1]))
            if isinstance(what, UnknownMessage):
                n_unknown += 1
            else:
                n_ok += 1
        else:
            msg_type, body = what
            frames.append(pack_frame(msg_type, seq, body))
            expected.append(("malformed", (int(msg_type), seq % (1 << 32))))
            n_malformed += 1
        seq += 1
    data = b"".join(g + f for g, f in zip(gaps, frames)) + gaps[-1]
    spans, at = [], 0
    for g, f in zip(gaps, frames + [b""]):
        spans.append((at, at + len(g)))
        at += len(g) + len(f)
    p = StreamParser()
    out = feed_all(p, chunked(data, cuts))
    assert len(out) == len(expected)
    for m, (kind, ref) in zip(out, expected):
        if kind == "msg":
            assert not isinstance(m, MalformedMessage), m
            assert encode(m, m.seq) == ref  # the same message, every field
        else:
            assert isinstance(m, MalformedMessage) and (m.msg_type, m.seq) == ref
    c = p.counters
    assert c.bytes_in == len(data)
    assert c.bytes_in_frames == sum(map(len, frames))
    assert c.bytes_discarded == sum(map(len, gaps))
    assert (c.frames_ok, c.unknown_type, c.malformed, c.unknown_version) == (n_ok, n_unknown, n_malformed,
                                                                              n_version)
    assert rejections(p) == expected_rejections(data, spans)
    assert sum(rejections(p).values()) == sum(g.count(SYNC) for g in gaps)
    assert c.resyncs == sum(1 for g in gaps[:-1] if g)
    assert (c.seq_gaps, c.frames_missing, c.seq_repeats) == (0, 0, 0)


test_interleaved_frames_and_garbage, test_interleaved_frames_and_garbage_slow = fuzz(
    fast=200, slow=4_000,
    items=st.lists(frame_items(), max_size=6), gaps=st.lists(GAPS, max_size=7),
    first_seq=st.one_of(U32, st.integers(0xFFFF_FFFC, 0xFFFF_FFFF)),
    cuts=st.lists(st.integers(0, 1 << 20), max_size=16))(_interleaved)


def _bit_flip(msgs: list, k: int, bit: int, cuts: list[int]) -> None:
    """One bit flipped in frame k: exactly that frame dropped, the next one kept, the loss counted."""
    k %= len(msgs)
    frames = [encode(m, 1000 + i) for i, m in enumerate(msgs)]
    bad = flip(frames[k], bit % (8 * len(frames[k])))
    data = b"".join(frames[:k] + [bad] + frames[k + 1:])
    p = StreamParser()
    out = feed_all(p, chunked(data, cuts))
    assert [encode(m, m.seq) for m in out] == frames[:k] + frames[k + 1:]
    c = p.counters
    assert c.bytes_discarded == len(bad) and c.bytes_in_frames == len(data) - len(bad)
    at = sum(map(len, frames[:k]))
    assert rejections(p) == expected_rejections(data, [(at, at + len(bad))])
    assert sum(rejections(p).values()) == bad.count(SYNC) and c.resyncs == (k < len(msgs) - 1)
    if bit % (8 * len(bad)) >= 8 * len(SYNC):  # the sync word is intact: the header or frame CRC caught it
        assert c.header_crc_errors + c.crc_errors >= 1
    assert (c.seq_gaps, c.frames_missing) == ((1, 1) if 0 < k < len(msgs) - 1 else (0, 0))
    assert c.seq_repeats == 0 and c.malformed == 0


test_single_bit_flip_drops_exactly_that_frame, test_single_bit_flip_drops_exactly_that_frame_slow = fuzz(
    fast=200, slow=3_000,
    msgs=st.lists(MESSAGES, min_size=1, max_size=6), k=st.integers(0, 5), bit=st.integers(0, 1 << 22),
    cuts=st.lists(st.integers(0, 1 << 20), max_size=8))(_bit_flip)


def _reserved_zeroed(msg_type: int, body: bytes) -> bytes:
    """`body` with its reserved fields set to 0 (what a re-encoding of the decoded message sends)."""
    b = bytearray(body)
    if msg_type == MsgType.ASCAN:
        b[ASCAN.size - 4:ASCAN.size] = bytes(4)
    elif msg_type in (MsgType.CONFIGURE, MsgType.STATUS_REPORT):
        off = STATUS.size if msg_type == MsgType.STATUS_REPORT else 0
        if msg_type == MsgType.STATUS_REPORT:
            b[5:8] = bytes(3)
        b[off + SETTINGS.size - 3:off + SETTINGS.size] = bytes(3)
    elif msg_type in (MsgType.ACK, MsgType.NAK):
        b[REPLY.size - 2:REPLY.size] = bytes(2)
    return bytes(b)


@st.composite
def bodies(draw) -> tuple[int, bytes]:
    """A (type, body) pair: arbitrary bytes, or a valid body with a few bytes overwritten, cut or extended."""
    if draw(st.booleans()):
        return draw(st.one_of(U8, st.sampled_from([int(t) for t in MsgType]))), draw(st.binary(max_size=160))
    msg_type, body = encode_body(draw(MESSAGES))
    b = bytearray(body)
    for _ in range(draw(st.integers(0, 3))):
        if b:
            b[draw(st.integers(0, len(b) - 1))] = draw(U8)
    edit = draw(st.sampled_from(["keep", "keep", "cut", "extend"]))
    if edit == "cut" and b:
        b = b[:draw(st.integers(0, len(b) - 1))]
    elif edit == "extend":
        b += draw(st.binary(min_size=1, max_size=8))
    return int(msg_type), bytes(b)


def _any_body(pair: tuple[int, bytes], seq: int) -> None:
    """Any body under a valid CRC: one message out, never an exception; a decoded one re-encodes to the frame."""
    msg_type, body = pair
    msg = decode_body(msg_type, seq, body)
    p = StreamParser()
    out = p.feed(pack_frame(msg_type, seq, body))
    assert len(out) == 1 and type(out[0]) is type(msg) and p.pending == 0
    if isinstance(msg, MalformedMessage):
        assert msg.msg_type == msg_type and msg.error and p.counters.malformed == 1
        return
    # decode accepts exactly what encode sends: the canonical frame is the input with its reserved bytes zeroed
    assert encode(msg, seq) == pack_frame(msg_type, seq, _reserved_zeroed(msg_type, body))
    assert encode(out[0], seq) == encode(msg, seq)
    if isinstance(msg, AScanFrame):
        phys = msg.physical_samples()
        assert phys.dtype == np.float32 and phys.shape == msg.samples.shape
        assert msg.sample_kind in tuple(SampleKind) and math.isfinite(msg.amplitude_scale)


test_any_body_decodes_or_is_malformed, test_any_body_decodes_or_is_malformed_slow = fuzz(
    fast=300, slow=6_000, pair=bodies(), seq=U32)(_any_body)


def _round_trip(msg, seq: int) -> None:
    """Every valid message survives encode -> parser unchanged (A-scan scale rounded to float32)."""
    frame = encode(msg, seq)
    p = StreamParser()
    (got,) = p.feed(frame)
    assert got.seq == seq and type(got) is type(msg) and encode(got, seq) == frame
    if isinstance(msg, AScanFrame):
        assert got.samples.tobytes() == msg.samples.tobytes() and got.samples.dtype == msg.samples.dtype
        assert (got.timestamp_us, got.cycle, got.step, got.steps_per_cycle, got.tx, got.rx) == (
            msg.timestamp_us, msg.cycle, msg.step, msg.steps_per_cycle, msg.tx, msg.rx)
        assert (got.sample_interval_ps, got.time_zero_ps) == (msg.sample_interval_ps, msg.time_zero_ps)
        assert got.sample_kind is SampleKind(msg.sample_kind)
        assert got.amplitude_scale == as_float32(msg.amplitude_scale) == msg.amplitude_scale  # SCALE32: exact
        with np.errstate(all="ignore"):
            ref = msg.samples.astype(np.float32) * np.float32(msg.amplitude_scale)
        np.testing.assert_array_equal(got.physical_samples(), ref)
    else:
        assert got == replace(msg, seq=seq)


test_every_message_round_trips, test_every_message_round_trips_slow = fuzz(
    fast=200, slow=3_000, msg=MESSAGES, seq=U32)(_round_trip)


def _quantize(values: list[float], fmt: SampleFormat) -> None:
    """quantize -> physical_samples restores values within half a quantisation step (plus float32 rounding)."""
    x = np.array(values, dtype=np.float64)
    samples, scale = quantize(x, fmt)
    assert samples.dtype == fmt.dtype and samples.shape == x.shape
    assert math.isfinite(scale) and scale > 0 and as_float32(scale) == scale
    f = AScanFrame(0, 0, 0, 1, 0, 0, samples, amplitude_scale=scale)
    (got,) = StreamParser().feed(encode(f, 0))
    phys = got.physical_samples().astype(np.float64)
    peak = float(np.max(np.abs(x)))
    tol = (0.5 * scale if fmt is not SampleFormat.FLOAT32 else 0.0) + 2.0 ** -22 * peak + 2e-45
    assert np.all(np.abs(phys - x) <= tol)
    full = np.iinfo(fmt.dtype).max if fmt is not SampleFormat.FLOAT32 else 0
    if full and peak / full >= np.finfo(np.float32).tiny:  # a normal float32 scale: the full range is used
        assert int(np.max(np.abs(samples.astype(np.int64)))) >= full * (1 - 2.0 ** -22)


test_quantize_restores_physical_values, test_quantize_restores_physical_values_slow = fuzz(
    fast=200, slow=2_000,
    values=st.lists(st.floats(min_value=-1e30, max_value=1e30, allow_nan=False), min_size=1, max_size=32),
    fmt=st.sampled_from(list(SampleFormat)))(_quantize)


# --- bulk random fuzzing (numpy generator, fixed seeds): the same properties on >= 10^5 streams in the slow job --
def _bits_float(rng: np.random.Generator, dtype: str, positive: bool) -> float:
    """A finite float with random bits (every exponent, subnormals included); > 0 if `positive`."""
    while True:
        v = float(np.abs(np.frombuffer(rng.bytes(np.dtype(dtype).itemsize), dtype)[0])) if positive else \
            float(np.frombuffer(rng.bytes(np.dtype(dtype).itemsize), dtype)[0])
        if math.isfinite(v) and (v > 0 or not positive):
            return v


def random_settings(rng: np.random.Generator) -> RadarSettings:
    """Valid settings with every field anywhere in its range."""
    per_step, n_steps = int(rng.integers(1, 4)), int(rng.integers(1, 5))
    pairs = rng.choice(1 << 16, per_step * n_steps, replace=False)
    return RadarSettings(n_samples=int(rng.integers(1, MAX_SAMPLES + 1)),
                         sample_format=SampleFormat(int(rng.integers(1, 4))),
                         cycle_period_us=int(rng.integers(1, 1 << 32)),
                         channels=tuple((int(c) >> 8, int(c) & 0xFF) for c in pairs), channels_per_step=per_step,
                         sample_interval_ps=_bits_float(rng, "<f8", True), time_zero_ps=_bits_float(rng, "<f8", False),
                         sample_kind=SampleKind(int(rng.integers(0, 2))))


def random_message(rng: np.random.Generator):
    """One valid message of any type, fields anywhere in their ranges."""
    kind = int(rng.integers(0, 8))
    u32 = lambda: int(rng.integers(0, 1 << 32))  # noqa: E731
    if kind <= 1:
        fmt = SampleFormat(int(rng.integers(1, 4)))
        n = int(rng.choice([512, MAX_SAMPLES])) if rng.random() < 1 / 64 else int(rng.integers(1, 33))
        samples = np.frombuffer(rng.bytes(n * fmt.size), fmt.dtype).copy()
        steps = int(rng.integers(1, 1 << 16))
        return AScanFrame(int(rng.integers(0, 1 << 64, dtype=np.uint64)), u32(), int(rng.integers(0, steps)), steps,
                          int(rng.integers(0, 256)), int(rng.integers(0, 256)), samples,
                          _bits_float(rng, "<f8", True), _bits_float(rng, "<f8", False), 0,
                          SampleKind(int(rng.integers(0, 2))), _bits_float(rng, "<f4", True))
    if kind == 2:
        return [Start(), Stop(), StatusRequest()][int(rng.integers(0, 3))]
    if kind == 3:
        return Configure(random_settings(rng))
    if kind == 4:
        return StatusReport(u32(), DeviceState(int(rng.integers(0, 3))), int(rng.integers(0, 1 << 64, dtype=np.uint64)),
                            u32(), u32(), u32(), u32(), random_settings(rng))
    if kind == 5:
        return (Ack if rng.random() < 0.5 else Nak)(u32(), int(rng.integers(0, 256)), int(rng.integers(0, 256)))
    known = {int(m) for m in MsgType}
    t = int(rng.choice([t for t in range(256) if t not in known]))
    return UnknownMessage(t, rng.bytes(int(rng.integers(0, 49))))


def random_gap(rng: np.random.Generator) -> bytes:
    """Up to 4 garbage atoms, as garbage_atoms() draws them."""
    atoms = []
    for _ in range(int(rng.integers(0, 5))):
        kind = int(rng.integers(0, 7))
        if kind == 0:
            atoms.append(rng.bytes(int(rng.integers(0, 65))))
        elif kind == 1:
            atoms.append(SYNC)
        elif kind == 2:
            atoms.append(SYNC[:int(rng.integers(1, 4))])
        elif kind == 3:
            atoms.append(header(int(rng.integers(0, 256)), 0, int(rng.integers(DEFAULT_MAX_BODY + 1, 1 << 32))))
        elif kind == 4:
            atoms.append(header(int(rng.integers(0, 256)), 0, int(rng.integers(0, 200_001))))
        else:
            frame = encode(random_message(rng), int(rng.integers(0, 1 << 32)))
            if kind == 5:
                k = int(rng.integers(1, len(frame)))
                atoms.append(frame[:k] + bytes([frame[k] ^ 0xFF]))
            else:
                atoms.append(flip(frame, int(rng.integers(0, 8 * len(frame)))))
    return b"".join(atoms)


def random_item(rng: np.random.Generator) -> tuple[str, object]:
    """A valid frame to put on the line, as frame_items() draws them."""
    r = int(rng.integers(0, 8))
    if r < 6:
        return "msg", random_message(rng)
    if r == 6:
        t = [MsgType.START, MsgType.ACK, MsgType.ASCAN][int(rng.integers(0, 3))]
        size = {MsgType.START: int(rng.integers(1, 17)), MsgType.ACK: int(rng.choice([0, 1, 7, 9, 16])),
                MsgType.ASCAN: int(rng.integers(0, ASCAN.size))}[t]
        return "malformed", (t, rng.bytes(size))
    v = int(rng.integers(0, 256))
    return "version", (1 if v == VERSION else v, rng.bytes(int(rng.integers(0, 33))))


def random_cuts(rng: np.random.Generator, k: int = 16) -> list[int]:
    """Chunk boundaries (taken mod the stream length + 1 by chunked())."""
    return [int(c) for c in rng.integers(0, 1 << 20, int(rng.integers(0, k + 1)))]


def _bulk(n: int, seed: int) -> dict[str, int]:
    """n rounds of the parser properties on numpy-random inputs; returns how many inputs each property got."""
    rng = np.random.default_rng(seed)
    counts = dict.fromkeys(["arbitrary", "interleaved", "bit_flip", "any_body"], 0)
    for _ in range(n):
        r = rng.random()
        if r < 0.25:
            data = rng.bytes(int(rng.integers(0, 4097)))
            if rng.random() < 0.5:  # sync words and prefixes sprinkled in
                parts = [data[i:i + 64] + (SYNC if rng.random() < 0.5 else SYNC[:3]) for i in range(0, len(data), 64)]
                data = b"".join(parts)
            _arbitrary_bytes(data, random_cuts(rng))
            counts["arbitrary"] += 1
        elif r < 0.6:
            m = int(rng.integers(0, 7))
            _interleaved([random_item(rng) for _ in range(m)], [random_gap(rng) for _ in range(m + 1)],
                         int(rng.choice([rng.integers(0, 1 << 32), rng.integers((1 << 32) - 4, 1 << 32)])),
                         random_cuts(rng))
            counts["interleaved"] += 1
        elif r < 0.85:
            msgs = [random_message(rng) for _ in range(int(rng.integers(1, 7)))]
            _bit_flip(msgs, int(rng.integers(0, 6)), int(rng.integers(0, 1 << 22)), random_cuts(rng, 8))
            counts["bit_flip"] += 1
        else:
            if rng.random() < 0.5:
                pair = (int(rng.integers(0, 256)), rng.bytes(int(rng.integers(0, 161))))
            else:
                msg_type, body = encode_body(random_message(rng))
                b = bytearray(body)
                for _ in range(int(rng.integers(0, 4))):
                    if b:
                        b[int(rng.integers(0, len(b)))] = int(rng.integers(0, 256))
                edit = int(rng.integers(0, 4))
                if edit == 2 and b:
                    b = b[:int(rng.integers(0, len(b)))]
                elif edit == 3:
                    b += rng.bytes(int(rng.integers(1, 9)))
                pair = (int(msg_type), bytes(b))
            _any_body(pair, int(rng.integers(0, 1 << 32)))
            counts["any_body"] += 1
    return counts


def test_bulk_random_streams():
    """A few hundred numpy-random inputs (keeps the bulk generator itself tested in the fast suite)."""
    assert sum(_bulk(400, seed=1).values()) == 400


@pytest.mark.slow
def test_bulk_random_streams_slow():
    """10^5 numpy-random inputs through the parser properties (with the hypothesis runs: > 10^5 in all)."""
    counts = _bulk(100_000, seed=2026)
    assert sum(counts.values()) == 100_000 and min(counts.values()) > 10_000


def test_settings_with_zero_channels_per_step_are_malformed_not_a_crash():
    """The slow fuzz job's find: a STATUS_REPORT whose settings block says 0 channels per step divided by zero."""
    body = (b"\x00" * 32 + b"\x01\x00\x00\x00\x01\x00\x00\x00\x00\x00\x00\x00\x00\x00\xf0?\x00\x00\x00\x00\x00"
            b"\x00\x00\x00\x01\x00\x01\x00\x00\x00\x00\x00\xd9\xc2")
    _any_body((20, body), 0)
