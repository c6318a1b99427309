"""Radar protocol byte layout: every message type round-trips, the PROTOCOL.md example is what the encoder makes."""

from __future__ import annotations

import re
import struct
import zlib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hil.radar import doc_example
from hil.radar.frame_format import (ASCAN, HEADER_SIZE, SYNC, VERSION, Ack, AScanFrame, Configure, DeviceState,
                                    MalformedMessage, MsgType, Nak, Reason, Start, StatusReport, StatusRequest, Stop,
                                    UnknownMessage, crc32, encode, frame_size, pack_frame, quantize)
from hil.radar.settings import ARRAY_3X4_CHANNELS, RadarSettings, SampleFormat, SampleKind, settings_for_preset
from hil.radar.stream_parser import StreamParser

pytestmark = pytest.mark.timeout(60)
PROTOCOL_MD = Path(__file__).resolve().parents[1] / "hil" / "PROTOCOL.md"


def decode_one(frame: bytes):
    p = StreamParser()
    msgs = p.feed(frame)
    assert len(msgs) == 1 and p.pending == 0 and p.counters.bytes_discarded == 0
    return msgs[0]


@pytest.mark.parametrize("fmt", list(SampleFormat))
def test_ascan_round_trip(fmt):
    rng = np.random.default_rng(int(fmt))
    if fmt is SampleFormat.FLOAT32:
        samples = rng.standard_normal(512).astype("<f4")
    else:
        info = np.iinfo(fmt.dtype)
        samples = rng.integers(info.min, info.max, 512, endpoint=True).astype(fmt.dtype)
    f = AScanFrame(2**40 + 5, 2**32 - 1, 5, 6, 2, 3, samples, 48.828125, -312.5,
                   sample_kind=SampleKind.RAW_MSEQUENCE, amplitude_scale=1.5e-4)
    raw = encode(f, 2**32 - 1)
    assert len(raw) == frame_size(512, fmt)
    g = decode_one(raw)
    assert isinstance(g, AScanFrame) and g.seq == 2**32 - 1
    assert (g.timestamp_us, g.cycle, g.step, g.steps_per_cycle, g.tx, g.rx) == (2**40 + 5, 2**32 - 1, 5, 6, 2, 3)
    assert (g.sample_interval_ps, g.time_zero_ps) == (48.828125, -312.5)
    assert g.sample_format is fmt and g.samples.dtype == fmt.dtype
    np.testing.assert_array_equal(g.samples, samples)
    assert g.sample_kind is SampleKind.RAW_MSEQUENCE and g.amplitude_scale == float(np.float32(1.5e-4))
    phys = g.physical_samples()
    assert phys.dtype == np.float32
    np.testing.assert_array_equal(phys, samples.astype(np.float32) * np.float32(1.5e-4))
    g.samples[0] = 0  # a writable copy, not a view of the parser's buffer


@pytest.mark.parametrize("settings", [settings_for_preset("array-3x4"), settings_for_preset("single-1x2"),
                                      RadarSettings(n_samples=65535, sample_format=SampleFormat.FLOAT32,
                                                    cycle_period_us=2**32 - 1, channels=((255, 0), (0, 255)),
                                                    channels_per_step=1, sample_interval_ps=1e-3,
                                                    time_zero_ps=-1e6, sample_kind=SampleKind.RAW_MSEQUENCE)])
def test_control_round_trip(settings):
    msgs = [Start(), Stop(), StatusRequest(), Configure(settings),
            StatusReport(17, DeviceState.STREAMING, 2**63 + 1, 9, 108, 2, 1, settings),
            StatusReport(0xFFFFFFFF, DeviceState.FAULT, 0, 0, 0, 0, 0, settings),
            Ack(2**32 - 1, int(MsgType.START)), Nak(12, int(MsgType.CONFIGURE), int(Reason.LINK_TOO_SLOW)),
            UnknownMessage(0x7F, b"\x01\x02\x03")]
    for seq, m in enumerate(msgs, start=100):
        g = decode_one(encode(m, seq))
        assert type(g) is type(m) and g.seq == seq
        assert g == replace(m, seq=seq)


def test_every_message_type_is_covered():
    assert {t.name for t in MsgType} == {"ASCAN", "START", "STOP", "CONFIGURE", "STATUS_REQUEST", "STATUS_REPORT",
                                         "ACK", "NAK"}


def test_malformed_bodies_are_reported_not_raised():
    assert isinstance(decode_one(pack_frame(MsgType.START, 1, b"\x00")), MalformedMessage)
    assert isinstance(decode_one(pack_frame(MsgType.ACK, 1, b"\x00" * 7)), MalformedMessage)
    good = encode(AScanFrame(0, 0, 0, 1, 0, 0, np.zeros(4, "<i2")), 0)
    body = bytearray(good[HEADER_SIZE:-4])
    body[18] = 9  # unknown sample format
    assert isinstance(decode_one(pack_frame(MsgType.ASCAN, 0, bytes(body))), MalformedMessage)
    bad_cfg = bytearray(encode(Configure(settings_for_preset()), 0)[HEADER_SIZE:-4])
    bad_cfg[25] = 5  # 12 channels are not a multiple of 5 per step
    m = decode_one(pack_frame(MsgType.CONFIGURE, 0, bytes(bad_cfg)))
    assert isinstance(m, MalformedMessage) and "multiple" in m.error


def test_ascan_fields_out_of_range_are_malformed_and_refused():
    good = encode(AScanFrame(0, 0, 0, 1, 0, 0, np.zeros(4, "<i2")), 0)
    body = bytes(good[HEADER_SIZE:-4])
    for offset, value, what in [(19, b"\x02", "kind"), (40, struct.pack("<f", 0.0), "amplitude_scale"),
                                (40, struct.pack("<f", float("nan")), "amplitude_scale"),
                                (40, struct.pack("<f", -1.0), "amplitude_scale"),
                                (24, struct.pack("<d", 0.0), "sample_interval"), (12, b"\x01\x00", "step"),
                                (14, b"\x00\x00", "step")]:
        bad = body[:offset] + value + body[offset + len(value):]
        m = decode_one(pack_frame(MsgType.ASCAN, 0, bad))
        assert isinstance(m, MalformedMessage) and what in m.error, (offset, m)
    for kw in [dict(amplitude_scale=0.0), dict(amplitude_scale=float("inf")), dict(amplitude_scale=1e39),
               dict(step=1), dict(sample_interval_ps=-1.0), dict(time_zero_ps=float("nan"))]:
        with pytest.raises(ValueError):
            encode(replace(AScanFrame(0, 0, 0, 1, 0, 0, np.zeros(4, "<i2")), **kw), 0)
    with pytest.raises(ValueError):
        encode(AScanFrame(0, 0, 0, 1, 0, 0, np.zeros(4, "<i2"), sample_kind=7), 0)
    assert ASCAN.size == 48


def test_quantize_uses_the_full_range_and_restores_values():
    x = np.array([0.0, 0.5, -1.25, 1e-3])
    q, scale = quantize(x, SampleFormat.INT16)
    assert q.dtype == np.dtype("<i2") and int(np.abs(q).max()) == 32767 and scale == float(np.float32(scale))
    assert scale * 32767 >= 1.25
    f = decode_one(encode(AScanFrame(0, 0, 0, 1, 0, 0, q, amplitude_scale=scale), 0))
    np.testing.assert_allclose(f.physical_samples(), x, atol=scale / 2 + 1e-7)
    q32, s32 = quantize(x, SampleFormat.INT32)
    assert int(np.abs(q32).max()) >= (2**31 - 1) * (1 - 2.0**-23) and s32 < scale / 60_000  # float32 scale
    qf, sf = quantize(x, SampleFormat.FLOAT32)
    assert sf == 1.0 and qf.dtype == np.dtype("<f4")
    assert quantize(np.zeros(3))[1] == 1.0 and not quantize(np.zeros(3))[0].any()
    with pytest.raises(ValueError):
        quantize(np.array([np.nan]))
    with pytest.raises(ValueError):
        quantize(np.array([1e300]), SampleFormat.FLOAT32)


def test_crc_is_zlib_ieee_little_endian():
    assert crc32(b"123456789") == 0xCBF43926  # the CRC-32/ISO-HDLC check value
    raw = encode(Start(), 5)
    assert raw[:4] == SYNC and raw[4] == VERSION == 2 and raw[5] == MsgType.START
    assert struct.unpack_from("<I", raw, 16)[0] == zlib.crc32(raw[:16])
    assert raw[-4:] == zlib.crc32(raw[:-4]).to_bytes(4, "little")


def test_switching_sequence_of_the_array():
    # seed 001: TX1-RX1,RX3 / TX2-RX1,RX3 / TX3-RX1,RX3 / TX1-RX2,RX4 / TX2-RX2,RX4 / TX3-RX2,RX4 (1-based)
    expected = [(1, 1), (1, 3), (2, 1), (2, 3), (3, 1), (3, 3), (1, 2), (1, 4), (2, 2), (2, 4), (3, 2), (3, 4)]
    assert [(t + 1, r + 1) for t, r in ARRAY_3X4_CHANNELS] == expected
    s = settings_for_preset("array-3x4")
    assert (s.n_steps, s.cycle_period_us, s.channels_per_step, s.n_samples) == (6, 280_000, 2, 512)
    assert settings_for_preset("single-1x2").channels == ((0, 0), (0, 1))


def test_invalid_settings_are_refused():
    with pytest.raises(ValueError, match="multiple"):
        RadarSettings(channels=((0, 0), (0, 1), (0, 2)), channels_per_step=2)
    with pytest.raises(ValueError, match="twice"):
        RadarSettings(channels=((0, 0), (0, 0)))
    with pytest.raises(ValueError, match="n_samples"):
        RadarSettings(n_samples=0)


def test_encoder_refuses_unencodable_samples():
    with pytest.raises(ValueError, match="dtype"):
        encode(AScanFrame(0, 0, 0, 1, 0, 0, np.zeros(4, np.float64)), 0)
    with pytest.raises(ValueError, match="1-D"):
        encode(AScanFrame(0, 0, 0, 1, 0, 0, np.zeros((2, 2), np.int16)), 0)


def test_protocol_md_example_is_the_encoder_output():
    text = PROTOCOL_MD.read_text()
    section = text.split(doc_example.BEGIN, 1)[1].split(doc_example.END, 1)[0]
    assert section.strip() == doc_example.example_markdown().strip()
    # and the hex blocks themselves, byte for byte, are the frames the encoder makes today
    blocks = re.findall(r"```text\n(.*?)```", section, re.S)
    frames = [bytes.fromhex(" ".join(line.split(":", 1)[1] for line in b.strip().splitlines())) for b in blocks]
    assert frames[0] == encode(doc_example.example_ascan(), doc_example.EXAMPLE_ASCAN_SEQ)
    assert frames[1] == encode(doc_example.EXAMPLE_ACK, doc_example.EXAMPLE_ACK_SEQ)
    f = decode_one(frames[0])
    np.testing.assert_array_equal(f.samples, [0, 100, -100, 32767, -32768, 1, 2, 3])
    assert f.sample_kind is SampleKind.IMPULSE_RESPONSE and f.amplitude_scale == 2.0 ** -15
    np.testing.assert_array_equal(f.physical_samples(), np.array([0, 100, -100, 32767, -32768, 1, 2, 3]) / 32768)
