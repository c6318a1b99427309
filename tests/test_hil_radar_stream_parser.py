"""Stream parser: every intact frame kept through garbage, splits, bit flips, truncation; every fault counted."""

from __future__ import annotations

import numpy as np
import pytest

from hil.radar.frame_format import (HEADER_SIZE, SYNC, Ack, AScanFrame, MsgType, Start, encode, pack_frame)
from hil.radar.stream_parser import SequenceTracker, ParserCounters, StreamParser

pytestmark = pytest.mark.timeout(120)


def ascan(k: int, n: int = 64) -> AScanFrame:
    samples = ((np.arange(n) * 31 + 977 * k) % 65536 - 32768).astype("<i2")
    return AScanFrame(1000 * k, k // 12, (k // 2) % 6, 6, (k // 2) % 3, k % 4, samples)


def frames(n: int, first_seq: int = 0, samples: int = 64) -> list[bytes]:
    return [encode(ascan(k, samples), first_seq + k) for k in range(n)]


def ids(msgs) -> list[int]:
    return [m.seq for m in msgs]


def check_accounting(p: StreamParser) -> None:
    c = p.counters
    assert c.bytes_in == c.bytes_in_frames + c.bytes_discarded + p.pending


def test_clean_stream_in_one_chunk():
    fr = frames(50)
    p = StreamParser()
    msgs = p.feed(b"".join(fr))
    assert ids(msgs) == list(range(50))
    for k, m in enumerate(msgs):
        np.testing.assert_array_equal(m.samples, ascan(k).samples)
    c = p.counters
    assert (c.frames_ok, c.bytes_discarded, c.resyncs, c.seq_gaps, c.crc_errors) == (50, 0, 0, 0, 0)
    check_accounting(p)


def test_split_at_every_byte_boundary():
    fr = frames(3, samples=16)
    data = b"".join(fr)
    for cut in range(1, len(data)):
        p = StreamParser()
        msgs = p.feed(data[:cut]) + p.feed(data[cut:])
        assert ids(msgs) == [0, 1, 2], cut
        assert p.counters.bytes_discarded == 0 and p.pending == 0
    # and one byte at a time
    p = StreamParser()
    msgs = [m for b in data for m in p.feed(bytes([b]))]
    assert ids(msgs) == [0, 1, 2] and p.counters.bytes_discarded == 0


def test_random_garbage_interleaved_keeps_every_frame():
    rng = np.random.default_rng(1)
    fr = frames(400)
    pieces, garbage = [], 0
    for f in fr:
        g = rng.integers(0, 256, int(rng.integers(0, 300)), dtype=np.uint8).tobytes()
        if rng.random() < 0.3:  # garbage that contains sync words and sync prefixes
            g = g[:10] + SYNC + g[10:40] + SYNC[:3] + g[40:]
        garbage += len(g)
        pieces += [g, f]
    data = b"".join(pieces)
    p = StreamParser()
    msgs, pos = [], 0
    while pos < len(data):  # random chunk sizes
        step = int(rng.integers(1, 5000))
        msgs += p.feed(data[pos:pos + step])
        pos += step
    assert ids(msgs) == list(range(400))
    c = p.counters
    assert c.frames_ok == 400 and c.seq_gaps == 0 and c.crc_errors == 0
    assert c.bytes_discarded == garbage and c.bytes_in_frames == sum(map(len, fr))
    assert 0 < c.resyncs <= 400
    check_accounting(p)


def test_flipped_bit_drops_that_frame_only():
    fr = frames(20)
    rng = np.random.default_rng(2)
    for trial in range(200):
        k = int(rng.integers(0, 20))
        bad = bytearray(fr[k])
        bit = int(rng.integers(0, 8 * len(bad)))
        bad[bit // 8] ^= 1 << (bit % 8)
        p = StreamParser()
        msgs = p.feed(b"".join(fr[:k] + [bytes(bad)] + fr[k + 1:]))
        assert ids(msgs) == [i for i in range(20) if i != k], (k, bit)
        c = p.counters
        # a flip in the sync word hides the frame; in the header, the header CRC catches it; else the frame CRC
        assert c.crc_errors + c.header_crc_errors + (bit < 32) >= 1
        if bit >= 8 * HEADER_SIZE:
            assert c.crc_errors == 1
        assert (c.seq_gaps, c.frames_missing) == ((1, 1) if 0 < k < 19 else (0, 0))  # k 0: nothing before it
        assert c.frames_ok == 19
        check_accounting(p)


def test_truncated_frames_then_intact_ones():
    fr = frames(10)
    cuts = {2: 5, 4: 30, 6: len(fr[6]) - 1}  # inside the header, inside the body, just before the CRC's end
    data = b"".join(f[:cuts[k]] if k in cuts else f for k, f in enumerate(fr))
    p = StreamParser()
    msgs = []
    for i in range(0, len(data), 97):
        msgs += p.feed(data[i:i + 97])
    msgs += p.expire()
    assert ids(msgs) == [k for k in range(10) if k not in cuts]
    assert p.counters.seq_gaps == 3 and p.counters.frames_missing == 3
    assert p.pending == 0
    check_accounting(p)


def test_truncated_frame_at_the_end_is_abandoned_by_expire():
    fr = frames(3, samples=512)
    p = StreamParser()
    msgs = p.feed(fr[0] + fr[1] + fr[2][:100])
    assert ids(msgs) == [0, 1] and p.pending == 100
    assert p.expire() == [] and p.counters.truncated == 1 and p.pending == 0
    check_accounting(p)
    # a short frame stuck behind a truncated long one comes out on expire
    short = encode(Ack(3, int(MsgType.START)), 9)
    p = StreamParser()
    assert p.feed(fr[0][:200] + short) == []
    out = p.expire()
    assert [type(m) for m in out] == [Ack] and out[0].seq == 9
    assert p.counters.truncated == 1


@pytest.mark.parametrize("bits", [16, 32])
def test_sequence_gaps_with_wraparound(bits):
    mod = 1 << bits
    c = ParserCounters()
    t = SequenceTracker(c, bits)
    seqs = [mod - 3, mod - 2, mod - 1, 0, 1, 5, 6, mod + 7]  # wraps cleanly, then a gap of 3
    for s in seqs:
        t.update(s)
    assert (c.seq_gaps, c.frames_missing, c.seq_repeats) == (1, 3, 0)
    t.update(7)  # duplicate (a retransmission)
    t.update(2)  # backwards (sender restart)
    assert c.seq_repeats == 2
    t.update(mod - 1)  # from 3 expected: mod - 4 ahead = behind by 4 -> backwards, not a huge gap
    assert c.seq_gaps == 1 and c.seq_repeats == 3


def test_sequence_gap_over_the_u32_wrap_in_a_stream():
    fr = [encode(Start(), s) for s in (2**32 - 2, 2**32 - 1, 0, 3, 4)]
    p = StreamParser()
    assert len(p.feed(b"".join(fr))) == 5
    assert (p.counters.seq_gaps, p.counters.frames_missing) == (1, 2)


def test_oversize_and_unknown_version_and_unknown_type():
    big = pack_frame(MsgType.ASCAN, 0, b"\x00" * 5000)
    v1 = pack_frame(MsgType.START, 1, b"", version=1)  # the superseded version: skipped whole
    unk = pack_frame(0x55, 2, b"abc")
    fr = frames(3, first_seq=3)
    p = StreamParser(max_body=4096)
    msgs = p.feed(big + fr[0] + v1 + fr[1] + unk + fr[2])
    assert [m.seq for m in msgs] == [3, 4, 2, 5]  # the unknown type is delivered as UnknownMessage (seq 2)
    c = p.counters
    assert (c.oversize, c.unknown_version, c.unknown_type, c.frames_ok) == (1, 1, 1, 3)
    assert c.bytes_discarded == len(big)  # the oversize frame's bytes were skipped as garbage
    check_accounting(p)


def test_false_sync_in_garbage_with_huge_length_does_not_stall():
    # a sync word followed by random bytes: header CRC fails at once, the next frame is not delayed
    fake = SYNC + b"\x01\x01\x00\x00" + b"\xff" * 12
    fr = frames(1)
    p = StreamParser()
    assert ids(p.feed(fake + fr[0])) == [0]
    assert p.counters.header_crc_errors == 1


def test_pure_garbage_keeps_at_most_a_sync_prefix():
    rng = np.random.default_rng(4)
    p = StreamParser()
    for _ in range(50):
        assert p.feed(rng.integers(0, 256, 10_000, dtype=np.uint8).tobytes()) == []
        assert p.pending < HEADER_SIZE  # a sync prefix, or a (false) sync word waiting for its header
    p.feed(SYNC[:2])
    assert p.pending >= 2
    check_accounting(p)
    p.expire()
    assert p.pending == 0
    check_accounting(p)
