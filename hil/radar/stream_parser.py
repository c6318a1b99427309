"""Streaming frame parser: feed arbitrary byte chunks, get every intact frame back, count everything else.

The parser never blocks (it only looks at what it was fed); the serial link calls `expire()` when no byte came
for its frame timeout, which abandons a frame that will never complete. Resynchronisation: search for the sync
word with `bytearray.find`, check the header CRC before trusting the length, check the frame CRC; after any
rejection the search restarts one byte after the rejected sync word, so a frame that follows a truncated or
corrupted one is kept. Invariant: bytes_in == bytes_in_frames + bytes_discarded + pending.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass

from hil.radar.frame_format import (HEADER, HEADER_CRC, HEADER_SIZE, SYNC, TRAILER_SIZE, VERSION,
                                    MalformedMessage, Message, UnknownMessage, crc32, decode_body)

logger = logging.getLogger(__name__)

DEFAULT_MAX_BODY = 1 << 20  # largest body accepted [B]; 65535 float32 samples need 262,188


@dataclass
class ParserCounters:
    """What the parser saw, in frames or bytes (all cumulative)."""

    bytes_in: int = 0  # bytes fed [B]
    bytes_in_frames: int = 0  # bytes of frames with a valid CRC (delivered or counted as unknown) [B]
    bytes_discarded: int = 0  # bytes skipped: garbage, rejected or truncated frames [B]
    frames_ok: int = 0  # frames delivered (valid CRC, known version)
    resyncs: int = 0  # times the frame boundary was found again after garbage or a rejected frame
    header_crc_errors: int = 0  # sync word followed by a header whose CRC is wrong (false sync or corruption)
    crc_errors: int = 0  # header right, frame CRC wrong: frame dropped
    oversize: int = 0  # header right, body length above the parser's limit: frame dropped
    unknown_version: int = 0  # complete frames of another protocol version: skipped
    unknown_type: int = 0  # valid frames of a type this code does not know (delivered as UnknownMessage)
    malformed: int = 0  # valid frames whose body does not fit their type (delivered as MalformedMessage)
    truncated: int = 0  # partial frames abandoned by expire() (no more bytes within the link's timeout)
    seq_gaps: int = 0  # sequence number jumped forward (frames lost in between)
    frames_missing: int = 0  # sum of the jumps: frames that never arrived
    seq_repeats: int = 0  # sequence number repeated or went backwards (retransmission or sender restart)

    def as_dict(self) -> dict[str, int]:
        """The counters as a plain dict."""
        return asdict(self)


class SequenceTracker:
    """Sequence-number continuity with `bits`-bit wraparound (the protocol's u32, or 16 for 16-bit senders)."""

    def __init__(self, counters: ParserCounters, bits: int = 32) -> None:
        if bits not in (8, 16, 32):
            raise ValueError(f"sequence width {bits} bits, expected 8, 16 or 32")
        self.modulus = 1 << bits
        self.expected: int | None = None
        self._c = counters

    def update(self, seq: int) -> int:
        """Record `seq`; return how many frames are missing before it (0 if none or a repeat)."""
        seq %= self.modulus
        missing = 0
        if self.expected is not None:
            delta = (seq - self.expected) % self.modulus
            if 0 < delta < self.modulus // 2:
                missing = delta
                self._c.seq_gaps += 1
                self._c.frames_missing += delta
                logger.debug("sequence gap: expected %d, got %d (%d missing)", self.expected, seq, delta)
            elif delta:
                self._c.seq_repeats += 1
                logger.debug("sequence repeat / backwards: expected %d, got %d", self.expected, seq)
        self.expected = (seq + 1) % self.modulus
        return missing


class StreamParser:
    """Incremental parser of one byte stream (one sender): `feed(chunk) -> [messages]`, `expire()` on timeout."""

    def __init__(self, max_body: int = DEFAULT_MAX_BODY, seq_bits: int = 32) -> None:
        self.max_body = int(max_body)
        self.counters = ParserCounters()
        self.sequence = SequenceTracker(self.counters, seq_bits)
        self._buf = bytearray()
        self._lost = False  # bytes were dropped since the last good frame

    @property
    def pending(self) -> int:
        """Bytes held waiting for the rest of a frame [B]."""
        return len(self._buf)

    def feed(self, data: bytes | bytearray | memoryview) -> list[Message]:
        """Append `data` and return every message completed by it, in stream order."""
        self.counters.bytes_in += len(data)
        self._buf += data
        return self._parse(final=False)

    def expire(self) -> list[Message]:
        """No more bytes are coming for now: abandon a pending partial frame and return frames found behind it."""
        if not self._buf:
            return []
        return self._parse(final=True)

    def _discard(self, n: int) -> None:
        if n > 0:
            self.counters.bytes_discarded += n
            self._lost = True

    def _parse(self, final: bool) -> list[Message]:
        out: list[Message] = []
        buf, c = self._buf, self.counters
        pos, end = 0, len(buf)
        mv = memoryview(buf)
        try:
            while True:
                i = buf.find(SYNC, pos)
                if i < 0:
                    # keep a tail that may be the start of a sync word (unless expiring)
                    keep = 0 if final else min(len(SYNC) - 1, end - pos)
                    while keep and not SYNC.startswith(bytes(buf[end - keep:end])):
                        keep -= 1
                    self._discard(end - keep - pos)
                    pos = end - keep
                    break
                self._discard(i - pos)
                pos = i
                if end - i < HEADER_SIZE:
                    if final:
                        c.truncated += 1
                        self._discard(1)
                        pos = i + 1
                        continue
                    break
                _sync, version, msg_type, _res, seq, body_len = HEADER.unpack_from(buf, i)
                (hcrc,) = HEADER_CRC.unpack_from(buf, i + HEADER.size)
                if crc32(mv[i:i + HEADER.size]) != hcrc:
                    c.header_crc_errors += 1
                    self._discard(1)
                    pos = i + 1
                    continue
                if body_len > self.max_body:
                    c.oversize += 1
                    logger.debug("oversize frame: body %d B > %d B", body_len, self.max_body)
                    self._discard(1)
                    pos = i + 1
                    continue
                total = HEADER_SIZE + body_len + TRAILER_SIZE
                if end - i < total:
                    if final:
                        c.truncated += 1
                        self._discard(1)
                        pos = i + 1
                        continue
                    break
                body_end = i + HEADER_SIZE + body_len
                if crc32(mv[i:body_end]) != int.from_bytes(buf[body_end:body_end + 4], "little"):
                    c.crc_errors += 1
                    self._discard(1)
                    pos = i + 1
                    continue
                pos = i + total
                c.bytes_in_frames += total
                if self._lost:
                    c.resyncs += 1
                    self._lost = False
                if version != VERSION:
                    c.unknown_version += 1
                    continue
                self.sequence.update(seq)
                msg = decode_body(msg_type, seq, bytearray(mv[i + HEADER_SIZE:body_end]))
                if isinstance(msg, UnknownMessage):
                    c.unknown_type += 1
                elif isinstance(msg, MalformedMessage):
                    c.malformed += 1
                    logger.debug("malformed frame seq %d: %s", seq, msg.error)
                else:
                    c.frames_ok += 1
                out.append(msg)
        finally:
            mv.release()
        if pos:
            del buf[:pos]
        return out
