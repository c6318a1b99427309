"""Closed loop over loopback UDP: a tiny test-side 'autopilot' speaks SITL's side of the JSON protocol."""

import json
import socket
import threading

import pytest

from hil.twin.ardupilot_json_physics import ArduPilotJsonPhysics, PhysicsConfig
from hil.twin.ardupilot_json_protocol import pack_servo_packet
from hil.twin.ardupilot_json_server import ArduPilotJsonServer
from hil.twin.ardupilot_motors import PwmMotorModel, ardupilot_airframe
from sim.flight.airframe import m600_pro

G = 9.80665
RATE = 400
AF = ardupilot_airframe(m600_pro(), "quad-x")
HOVER = round(PwmMotorModel().pwm_for_fraction(AF.hover_thrust / AF.thrust_max))


@pytest.fixture
def link():
    """A running server on an ephemeral loopback port and a client socket; both closed, thread joined."""
    make = lambda: ArduPilotJsonPhysics(AF, "quad-x", config=PhysicsConfig(spawn_height=10.0))  # noqa: E731
    server = ArduPilotJsonServer(make, "127.0.0.1", 0)
    th = threading.Thread(target=server.serve, kwargs={"max_datagrams": 5000, "idle_timeout_s": 10.0}, daemon=True)
    th.start()
    cli = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    cli.bind(("127.0.0.1", 0))
    cli.settimeout(2.0)
    try:
        yield server, cli
    finally:
        server.stop()
        th.join(timeout=5.0)
        server.close()
        cli.close()
    assert not th.is_alive()


def _exchange(server, cli, data):
    cli.sendto(data, server.address)
    raw, _ = cli.recvfrom(65536)
    lines = [x for x in raw.decode("ascii").split("\n") if x]
    assert raw.startswith(b"\n{") and raw.endswith(b"}\n") and len(lines) == 1
    return json.loads(lines[0])


def test_lockstep_hover_time_and_resend(link):
    server, cli = link
    pwm = [HOVER] * 4 + [1500] * 4
    ts, acc = [], []
    for n in range(600):  # 1.5 s of physics
        d = _exchange(server, cli, pack_servo_packet(RATE, n, pwm))
        ts.append(d["timestamp"])
        acc.append(d["imu"]["accel_body"][2])
        assert set(d) >= {"timestamp", "imu", "position", "velocity", "attitude", "quaternion"}
    assert ts == pytest.approx([(n + 1) / RATE for n in range(600)], abs=1e-12)  # 1/frame_rate per packet
    assert acc[-1] == pytest.approx(-G, abs=0.15)  # hover thrust: near-zero vertical acceleration
    again = _exchange(server, cli, pack_servo_packet(RATE, 599, pwm))  # resend of the last frame
    assert again["timestamp"] == ts[-1]
    nxt = _exchange(server, cli, pack_servo_packet(RATE, 600, pwm))
    assert nxt["timestamp"] == pytest.approx(ts[-1] + 1 / RATE, abs=1e-12)
    c = server.counters
    assert (c.steps, c.resends, c.replies, c.bad_packets) == (601, 1, 602, 0)


def test_malformed_lost_and_restart(link):
    server, cli = link
    for n in range(3):
        _exchange(server, cli, pack_servo_packet(RATE, n, [1000] * 16))
    cli.sendto(b"\x00\x01garbage", server.address)  # magic 256: no reply, counted
    cli.sendto(pack_servo_packet(0, 3, [1000] * 4), server.address)  # frame_rate 0: no reply
    d = _exchange(server, cli, pack_servo_packet(RATE, 10, [1000] * 32, channels=32))  # frames 3..9 lost
    assert d["timestamp"] == pytest.approx(4 / RATE)  # one step per packet received
    d = _exchange(server, cli, pack_servo_packet(RATE, 0, [1000] * 16))  # SITL restarted
    assert d["timestamp"] == pytest.approx(1 / RATE)
    c = server.counters
    assert c.bad_packets == 2 and c.frames_lost == 7 and c.restarts == 1 and c.replies == 5
    assert c.bad_reasons == {"bad magic": 1, "frame_rate 0": 1}
