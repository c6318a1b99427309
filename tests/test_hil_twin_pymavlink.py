"""The twin vehicle against a plain pymavlink client: heartbeat, streams, params, mission round trip, commands,
and the physics (take-off to the commanded height above ground, waypoints reached within their radius)."""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gprsar.geodesy import enu_to_wgs84
from tests.twin_helpers import HOME, make_twin
from tests.udp_ports import free_udp_port

M = mavlink2
pytestmark = pytest.mark.timeout(240)


class Client:
    """A GCS on 127.0.0.1:port that the twin streams to."""

    def __init__(self, port: int, vehicle_addr: tuple) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        self.addr = vehicle_addr
        self.seen: dict[str, object] = {}
        self.counts: dict[str, int] = {}

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.addr)

    def messages(self, duration: float):
        """Every message received for `duration` [s] (recorded in seen / counts as it arrives)."""
        t_end = time.monotonic() + duration
        while time.monotonic() < t_end:
            try:
                data, _ = self.sock.recvfrom(65535)
            except socket.timeout:
                continue
            for m in self.mav.parse_buffer(data) or []:
                t = m.get_type()
                self.seen[t] = m
                self.counts[t] = self.counts.get(t, 0) + 1
                yield m

    def recv(self, types, timeout: float = 5.0, cond=lambda m: True):
        """First message of one of `types` satisfying cond within timeout [s] (None if none)."""
        types = (types,) if isinstance(types, str) else tuple(types)
        return next((m for m in self.messages(timeout) if m.get_type() in types and cond(m)), None)

    def command(self, cmd: int, *params: float, timeout: float = 5.0):
        """COMMAND_LONG to (1, 1); the COMMAND_ACK."""
        p = list(params) + [0.0] * (7 - len(params))
        self.send(self.mav.command_long_encode(1, 1, cmd, 0, *p))
        return self.recv("COMMAND_ACK", timeout, lambda m: m.command == cmd)


@pytest.fixture()
def twin():
    port = free_udp_port()
    v = make_twin(port, speedup=4.0)
    c = Client(port, v.address)
    v.start()
    yield v, c
    v.close()
    c.sock.close()


def _mission(points_enu, h, radius=0.25):
    """MISSION_ITEM_INT list: takeoff, speed, waypoints at ENU points, land."""
    mav = M.MAVLink(None, 255, 190)
    items = [(M.MAV_CMD_NAV_TAKEOFF, 3, (0, 0, 0, math.nan), HOME.lat_deg, HOME.lon_deg, h),
             (M.MAV_CMD_DO_CHANGE_SPEED, 2, (1, 1.0, -1, 0), 0, 0, 0)]
    for e, n in points_enu:
        lat, lon, _ = enu_to_wgs84(np.array([e, n, 0.0]), HOME)
        items.append((M.MAV_CMD_NAV_WAYPOINT, 3, (0, radius, 0, math.nan), lat, lon, h))
    items.append((M.MAV_CMD_NAV_LAND, 3, (0, 0, 0, math.nan), 0, 0, 0))
    out = []
    for seq, (cmd, frame, p, lat, lon, alt) in enumerate(items):
        glob = frame == 3
        x, y = (int(round(lat * 1e7)), int(round(lon * 1e7))) if glob else (int(lat), int(lon))
        out.append(mav.mission_item_int_encode(1, 1, seq, frame, cmd, 1 if seq == 0 else 0, 1, *p, x, y, alt, 0))
    return out


def _upload(c: Client, items) -> int:
    c.send(c.mav.mission_count_encode(1, 1, len(items), 0))
    while True:
        m = c.recv(("MISSION_REQUEST_INT", "MISSION_ACK"), 5.0)
        assert m is not None, "no mission request / ack"
        if m.get_type() == "MISSION_ACK":
            return m.type
        c.send(items[m.seq])


def test_heartbeat_streams_params(twin):
    v, c = twin
    hb = c.recv("HEARTBEAT", 60.0)  # generous: a cold numba cache compiles the core first
    assert hb is not None and hb.get_srcComponent() == 1 and hb.type == M.MAV_TYPE_QUADROTOR
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == (4 << 16) | (3 << 24)  # AUTO.LOITER
    c.recv("NONE", 2.0)  # collect streams for 2 s
    for t in ("SYS_STATUS", "EXTENDED_SYS_STATE", "BATTERY_STATUS", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED",
              "ATTITUDE", "ATTITUDE_QUATERNION", "GPS_RAW_INT", "DISTANCE_SENSOR", "SYSTEM_TIME", "HOME_POSITION"):
        assert t in c.seen, f"{t} not streamed"
    assert c.counts["ATTITUDE"] >= 20
    assert c.seen["GPS_RAW_INT"].fix_type in (3, 5, 6)
    assert c.seen["EXTENDED_SYS_STATE"].landed_state == 1
    hp = c.seen["HOME_POSITION"]
    assert abs(hp.latitude * 1e-7 - HOME.lat_deg) < 1e-6
    # REQUEST_MESSAGE for AUTOPILOT_VERSION
    ack = c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack is not None and ack.result == 0
    av = c.recv("AUTOPILOT_VERSION", 3.0)
    assert av is not None and av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    # SET_MESSAGE_INTERVAL: switch ATTITUDE off
    ack = c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -1)
    assert ack is not None and ack.result == 0
    c.recv("NONE", 0.3)
    assert c.recv("ATTITUDE", 1.0) is None
    # params: list, read, set
    c.send(c.mav.param_request_read_encode(1, 1, b"MIS_TAKEOFF_ALT", -1))
    pv = c.recv("PARAM_VALUE", 3.0, lambda m: m.param_id == "MIS_TAKEOFF_ALT")
    assert pv is not None and pv.param_value == pytest.approx(2.5)
    c.send(c.mav.param_set_encode(1, 1, b"MIS_TAKEOFF_ALT", 1.5, 9))
    pv = c.recv("PARAM_VALUE", 3.0, lambda m: m.param_id == "MIS_TAKEOFF_ALT")
    assert pv is not None and pv.param_value == pytest.approx(1.5)
    # the horizontal acceleration limit: PX4's MPC_ACC_HOR, the guidance's accel_max (the scenario's, 0.5 here)
    c.send(c.mav.param_request_read_encode(1, 1, b"MPC_ACC_HOR", -1))
    pv = c.recv("PARAM_VALUE", 3.0, lambda m: m.param_id == "MPC_ACC_HOR")
    assert pv is not None and pv.param_value == pytest.approx(v.guidance.config.accel_max) == pytest.approx(0.5)
    c.send(c.mav.param_set_encode(1, 1, b"MPC_ACC_HOR", 0.8, 9))
    pv = c.recv("PARAM_VALUE", 3.0, lambda m: m.param_id == "MPC_ACC_HOR")
    assert pv is not None and pv.param_value == pytest.approx(0.8)
    assert v.guidance.config.accel_max == pytest.approx(0.8)
    c.send(c.mav.param_request_list_encode(1, 1))
    pv = c.recv("PARAM_VALUE", 3.0)
    assert pv is not None and pv.param_count == len(v.params)
    # timesync
    c.send(c.mav.timesync_encode(0, 12345))
    ts = c.recv("TIMESYNC", 3.0, lambda m: m.ts1 == 12345)
    assert ts is not None and ts.tc1 > 0
    # on the vehicle clock that time_boot_ms counts (simulated time), as PX4 answers with its boot time
    pos = c.recv("GLOBAL_POSITION_INT", 3.0)
    assert pos is not None and abs(pos.time_boot_ms * 1e-3 - ts.tc1 * 1e-9) < 2.0


def test_mission_round_trip_and_commands(twin):
    v, c = twin
    assert c.recv("HEARTBEAT", 60.0) is not None
    items = _mission([(1.0, 0.0), (1.0, 2.0)], 1.5)
    assert _upload(c, items) == M.MAV_MISSION_ACCEPTED
    c.send(c.mav.mission_request_list_encode(1, 1, 0))
    cnt = c.recv("MISSION_COUNT", 3.0)
    assert cnt is not None and cnt.count == len(items)
    back = []
    for k in range(cnt.count):
        c.send(c.mav.mission_request_int_encode(1, 1, k, 0))
        it = c.recv("MISSION_ITEM_INT", 3.0, lambda m, k=k: m.seq == k)
        assert it is not None
        back.append(it)
    c.send(c.mav.mission_ack_encode(1, 1, 0, 0))
    assert sum(it.current for it in back) == 1
    for a, b in zip(items, back):
        assert (a.command, a.frame, a.x, a.y) == (b.command, b.frame, b.x, b.y)
        assert a.z == pytest.approx(b.z)
    # commands: takeoff refused while disarmed; arm, take off, land
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan).result == 2
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    hb = c.recv("HEARTBEAT", 3.0, lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb is not None
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, HOME.alt_m + 1.2).result == 0
    assert v.mode == (4, 2)  # AUTO.TAKEOFF, then AUTO.LOITER once there
    # the true height above ground converges to the commanded 1.2 m (+ ground clearance of the takeoff point)
    t_end = time.monotonic() + 20
    h = []
    while time.monotonic() < t_end:
        c.recv("NONE", 0.5)
        with v.lock:
            h.append(v.driver.state.h_agl_true)
        if len(h) > 6 and all(abs(x - 1.2) < 0.1 for x in h[-4:]):
            break
    assert abs(h[-1] - 1.2) < 0.1, h
    assert c.seen["EXTENDED_SYS_STATE"].landed_state == 2
    assert c.command(M.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan).result == 0
    hb = c.recv("HEARTBEAT", 30.0, lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb is not None, "no auto-disarm after landing"
    assert v.counters.handler_errors == 0


def test_mission_flown_waypoints_within_radius(twin):
    v, c = twin
    assert c.recv("HEARTBEAT", 60.0) is not None
    pts = [(1.5, 0.0), (1.5, 2.0), (0.0, 2.0)]
    items = _mission(pts, 1.5, radius=0.25)
    assert _upload(c, items) == M.MAV_MISSION_ACCEPTED
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 4).result == 0
    reached = {}
    t_end = time.monotonic() + 60
    while time.monotonic() < t_end and len(reached) < len(items):
        m = c.recv("MISSION_ITEM_REACHED", 1.0)
        if m is not None:
            with v.lock:
                reached[m.seq] = (np.array(v.driver.state.pos_true), v.driver.state.h_agl_true)
    assert sorted(reached) == list(range(len(items))), reached
    for k, (e, n) in enumerate(pts):
        p, h = reached[2 + k]
        assert math.hypot(p[0] - e, p[1] - n) <= 0.25 + 0.05, (k, p)  # read a little after the event
        assert abs(h - 1.5) < 0.2


def test_time_boot_ms_never_goes_back_across_the_streams():
    """Every message with a time_boot_ms, whatever its stream, is stamped no earlier than the one before it
    (the bench's boot-clock monitor would count a step back as a reboot)."""
    port = free_udp_port()
    v = make_twin(port, speedup=10.0)
    c = Client(port, v.address)
    v.start()
    try:
        stamps = [m.time_boot_ms for m in c.messages(4.0) if getattr(m, "time_boot_ms", None) is not None]
    finally:
        v.close()
        c.sock.close()
    assert len(stamps) > 300 and np.all(np.diff(stamps) >= 0), np.flatnonzero(np.diff(stamps) < 0)[:5]
