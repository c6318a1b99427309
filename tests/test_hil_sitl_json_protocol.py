"""ArduPilot SITL JSON wire format: servo packets hand-packed from the documented layout, golden JSON replies."""

import json
import math
import struct

import pytest

from hil.twin.ardupilot_json_protocol import (
    FIRST, LOST, NEXT, PACKET_SIZE_16, PACKET_SIZE_32, RESEND, RESTART, FrameCounter, JsonState, encode_state,
    encode_state_line, pack_servo_packet, parse_servo_packet,
)

G = 9.80665


def _hand_packed(magic, rate, count, pwm):
    # the documented layout: uint16 magic, uint16 frame_rate, uint32 frame_count, uint16 pwm[n], little-endian
    return struct.pack(f"<HHI{len(pwm)}H", magic, rate, count, *pwm)


def test_sizes_follow_the_documented_layout():
    assert PACKET_SIZE_16 == 40 and PACKET_SIZE_32 == 72


def test_parse_16_channel_packet():
    pwm = [1000 + 10 * i for i in range(16)]
    p = parse_servo_packet(_hand_packed(18458, 400, 123456, pwm))
    assert p.ok and p.magic == 18458 and p.frame_rate == 400 and p.frame_count == 123456
    assert p.pwm == tuple(pwm) and p.dt == pytest.approx(1 / 400)


def test_parse_32_channel_packet():
    pwm = [1100 + i for i in range(32)]
    p = parse_servo_packet(_hand_packed(29569, 1200, 7, pwm))
    assert p.ok and len(p.pwm) == 32 and p.pwm[31] == 1131 and p.frame_rate == 1200


def test_pack_matches_hand_packing():
    pwm = [1500] * 4
    assert pack_servo_packet(400, 9, pwm) == _hand_packed(18458, 400, 9, pwm + [0] * 12)
    assert pack_servo_packet(400, 9, pwm, channels=32) == _hand_packed(29569, 400, 9, pwm + [0] * 28)


@pytest.mark.parametrize("data, reason", [
    (b"", "short packet"),
    (b"\x1a\x48\x90", "short packet"),
    (_hand_packed(12345, 400, 1, [1000] * 16), "bad magic"),
    (_hand_packed(18458, 400, 1, [1000] * 15), "wrong size"),
    (_hand_packed(18458, 400, 1, [1000] * 16) + b"\x00", "wrong size"),
    (_hand_packed(29569, 400, 1, [1000] * 16), "wrong size"),  # 32-channel magic, 16 channels
    (_hand_packed(18458, 0, 1, [1000] * 16), "frame_rate 0"),
])
def test_malformed_packets_are_flagged_not_raised(data, reason):
    p = parse_servo_packet(data)
    assert not p.ok and p.error.startswith(reason) and math.isnan(p.dt)


def test_frame_counter_cases():
    fc = FrameCounter()
    kinds = [fc.classify(n) for n in (0, 1, 2, 2, 3, 7, 8, 0, 1)]
    assert kinds == [FIRST, NEXT, NEXT, RESEND, NEXT, LOST, NEXT, RESTART, NEXT]
    assert fc.frames_lost == 3  # 4, 5, 6
    assert fc.counts == {FIRST: 1, NEXT: 5, RESEND: 1, LOST: 1, RESTART: 1}


def _state(**kw):
    base = dict(timestamp=1.25, gyro=(0.1, -0.2, 0.0), accel_body=(0.0, 0.0, -G), position=(1.0, 2.0, -3.5),
                velocity=(0.5, 0.0, -0.25), attitude=(0.0, 0.0, 1.5), quaternion=(1.0, 0.0, 0.0, 0.0))
    base.update(kw)
    return JsonState(**base)


GOLDEN = ('{"timestamp":1.25,"imu":{"gyro":[0.1,-0.2,0],"accel_body":[0,0,-9.80665]},"position":[1.0,2.0,-3.5],'
          '"velocity":[0.5,0,-0.25],"attitude":[0,0,1.5],"quaternion":[1,0,0,0]}')


def test_golden_reply_key_order_and_separators():
    s = encode_state(_state())
    assert s == GOLDEN
    assert ": " not in s and ", " not in s  # SITL's sscanf("[%f, %f, %f]") needs '[' right after '":'
    d = json.loads(s)
    assert list(d) == ["timestamp", "imu", "position", "velocity", "attitude", "quaternion"]
    assert list(d["imu"]) == ["gyro", "accel_body"]
    assert d["imu"]["accel_body"] == [0, 0, -G] and d["position"] == [1.0, 2.0, -3.5]


def test_line_is_newline_framed_ascii():
    line = encode_state_line(_state())
    assert line == ("\n" + GOLDEN + "\n").encode("ascii")
    assert [json.loads(x) for x in line.decode().splitlines() if x] == [json.loads(GOLDEN)]


def test_optional_fields_and_nan_never_emitted():
    s = encode_state(_state(rangefinders=(1.5, math.nan), airspeed=3.0, windvane=(0.5, 2.0)))
    assert "NaN" not in s and "nan" not in s and "rng_2" not in s
    d = json.loads(s)
    assert d["rng_1"] == 1.5 and d["airspeed"] == 3.0 and d["windvane"] == {"direction": 0.5, "speed": 2.0}
    assert list(d)[-3:] == ["rng_1", "airspeed", "windvane"]
    with pytest.raises(ValueError, match="not finite"):
        encode_state(_state(position=(0.0, math.nan, 0.0)))
    with pytest.raises(ValueError, match="not finite"):
        encode_state(_state(timestamp=math.inf))


def test_round_trip_precision():
    t = 3600.0 + 1.0 / 1200.0
    d = json.loads(encode_state(_state(timestamp=t, position=(1234.56789012345, -0.1, 1e-7),
                                       gyro=(1e-9, 0.123456789, -3.0))))
    assert d["timestamp"] == t  # double, exact
    assert d["position"] == [1234.56789012345, -0.1, 1e-7]
    assert d["imu"]["gyro"] == pytest.approx([1e-9, 0.123456789, -3.0], rel=1e-8)
