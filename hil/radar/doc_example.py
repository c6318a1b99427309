"""The worked examples of hil/PROTOCOL.md, generated from the encoder (a test checks the doc against them).

`python -m hil.radar.doc_example` prints the markdown between the `<!-- example:begin -->` and
`<!-- example:end -->` markers of hil/PROTOCOL.md.
"""

from __future__ import annotations

import struct
import sys

import numpy as np

from hil.radar.frame_format import (ASCAN, HEADER_SIZE, VERSION, Ack, AScanFrame, MsgType, crc32, encode)
from hil.radar.settings import SampleKind

BEGIN, END = "<!-- example:begin -->", "<!-- example:end -->"


def example_ascan() -> AScanFrame:
    """The example A-scan: TX2-RX3, step 1 of 6, cycle 42, 8 int16 impulse-response samples x 2^-15, 50 ps."""
    samples = np.array([0, 100, -100, 32767, -32768, 1, 2, 3], dtype="<i2")
    return AScanFrame(timestamp_us=12_345_678, cycle=42, step=1, steps_per_cycle=6, tx=1, rx=2,
                      samples=samples, sample_interval_ps=50.0, time_zero_ps=-200.0,
                      sample_kind=SampleKind.IMPULSE_RESPONSE, amplitude_scale=2.0 ** -15)


EXAMPLE_ASCAN_SEQ = 7
EXAMPLE_ACK = Ack(acked_seq=3, acked_type=int(MsgType.CONFIGURE))
EXAMPLE_ACK_SEQ = 8


def hex_dump(data: bytes, width: int = 16) -> str:
    """`data` as lines of `width` space-separated hex bytes, each prefixed by its offset."""
    return "\n".join(f"{i:04x}: " + " ".join(f"{b:02x}" for b in data[i:i + width])
                     for i in range(0, len(data), width))


def _row(off: int, n: int, field: str, value: str, frame: bytes) -> str:
    return f"| {off} | {n} | {field} | {value} | `{frame[off:off + n].hex(' ')}` |"


def ascan_field_table(frame: bytes) -> str:
    """Markdown table of the example A-scan frame, field by field."""
    f = example_ascan()
    b = HEADER_SIZE
    n = f.samples.size
    body_len = ASCAN.size + 2 * n
    s = ASCAN.size
    rows = [
        "| offset | bytes | field | value | bytes on the wire |",
        "| ---: | ---: | --- | --- | --- |",
        _row(0, 4, "sync", "A5 5A 47 52", frame),
        _row(4, 1, "version", str(VERSION), frame),
        _row(5, 1, "type", "0x01 ASCAN", frame),
        _row(6, 2, "reserved", "0", frame),
        _row(8, 4, "seq", str(EXAMPLE_ASCAN_SEQ), frame),
        _row(12, 4, "body_len", str(body_len), frame),
        _row(16, 4, "header_crc", f"0x{struct.unpack_from('<I', frame, 16)[0]:08x} = CRC-32 of bytes 0..15",
             frame),
        _row(b + 0, 8, "timestamp_us", f"{f.timestamp_us}", frame),
        _row(b + 8, 4, "cycle", str(f.cycle), frame),
        _row(b + 12, 2, "step", str(f.step), frame),
        _row(b + 14, 2, "steps_per_cycle", str(f.steps_per_cycle), frame),
        _row(b + 16, 1, "tx", f"{f.tx} (TX{f.tx + 1})", frame),
        _row(b + 17, 1, "rx", f"{f.rx} (RX{f.rx + 1})", frame),
        _row(b + 18, 1, "sample_format", "1 int16", frame),
        _row(b + 19, 1, "sample_kind", f"{int(f.sample_kind)} impulse response", frame),
        _row(b + 20, 4, "n_samples", str(n), frame),
        _row(b + 24, 8, "sample_interval_ps", f"{f.sample_interval_ps}", frame),
        _row(b + 32, 8, "time_zero_ps", f"{f.time_zero_ps}", frame),
        _row(b + 40, 4, "amplitude_scale", f"{f.amplitude_scale!r} = 2^-15", frame),
        _row(b + 44, 4, "reserved", "0", frame),
        _row(b + s, 2 * n, "samples", ", ".join(str(int(v)) for v in f.samples), frame),
        _row(b + body_len, 4, "crc", f"0x{crc32(frame[:b + body_len]):08x} = CRC-32 of bytes 0..{b + body_len - 1}",
             frame),
    ]
    return "\n".join(rows)


def example_markdown() -> str:
    """The example section of hil/PROTOCOL.md (between the markers, markers excluded)."""
    ascan = encode(example_ascan(), EXAMPLE_ASCAN_SEQ)
    ack = encode(EXAMPLE_ACK, EXAMPLE_ACK_SEQ)
    phys = ", ".join(f"{v:g}" for v in example_ascan().physical_samples())
    return "\n".join([
        f"A-scan of TX2-RX3 (tx 1, rx 2), step 1 of 6 of cycle 42, radar time 12,345,678 us, 8 int16 samples of "
        f"the impulse response with amplitude scale 2^-15, sequence number {EXAMPLE_ASCAN_SEQ}: {len(ascan)} bytes.",
        "",
        ascan_field_table(ascan),
        "",
        f"Physical samples (sample x amplitude_scale, `physical_samples()`): {phys}.",
        "",
        "The whole frame:",
        "",
        "```text",
        hex_dump(ascan),
        "```",
        "",
        f"ACK (sequence number {EXAMPLE_ACK_SEQ}) of the CONFIGURE the host sent as sequence number "
        f"{EXAMPLE_ACK.acked_seq}: {len(ack)} bytes.",
        "",
        "```text",
        hex_dump(ack),
        "```",
    ])


if __name__ == "__main__":
    sys.stdout.write(example_markdown() + "\n")
