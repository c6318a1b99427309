"""Data-link-loss failsafe of the twin (COM_DL_LOSS_T / NAV_DLL_ACT): a pymavlink GCS sending heartbeats arms and
takes off, goes silent, and the vehicle holds, returns or lands (or, with NAV_DLL_ACT=0, does nothing)."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gprsar.geodesy import enu_to_wgs84
from hil.twin.failsafe import DataLinkFailsafe
from hil.twin.params import ParamTable, default_params
from hil.twin.vehicle import px4_custom_mode
from tests.test_hil_twin_pymavlink import Client
from tests.twin_helpers import HOME, make_twin
from tests.udp_ports import free_udp_port

M = mavlink2
pytestmark = pytest.mark.timeout(120)
LOSS_T = 2.0  # COM_DL_LOSS_T [s simulated]
SPEEDUP = 4.0
HOLD, RTL, LAND = px4_custom_mode(4, 3), px4_custom_mode(4, 5), px4_custom_mode(4, 6)


class Heartbeats:
    """A GCS heartbeat at 5 Hz wall (1.25 s simulated at SPEEDUP 4) from the client's socket while on."""

    def __init__(self, c: Client) -> None:
        self.c, self.on, self.quit = c, threading.Event(), threading.Event()
        self.mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.th = threading.Thread(target=self._run, daemon=True)
        self.th.start()

    def _run(self) -> None:
        while not self.quit.wait(0.2):
            if self.on.is_set():
                msg = self.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                self.c.sock.sendto(msg.pack(self.mav), self.c.addr)

    def close(self) -> None:
        self.quit.set()
        self.th.join(2.0)


@pytest.fixture()
def flying():
    """A twin at SPEEDUP 4 flying at 1.5 m, 2 m east of home, with a heartbeat-sending client."""
    port = free_udp_port()
    v = make_twin(port, speedup=SPEEDUP, seed=5)
    c = Client(port, v.address)
    v.start()
    hb = Heartbeats(c)
    hb.on.set()
    try:
        assert c.recv("HEARTBEAT", 60.0) is not None  # the first step may JIT-compile (cold numba cache)
        for name, value in (("COM_DL_LOSS_T", LOSS_T), ("RTL_RETURN_ALT", 1.5)):
            c.send(c.mav.param_set_encode(1, 1, name.encode(), value, 9))
            assert c.recv("PARAM_VALUE", 3.0, lambda m, n=name: m.param_id == n) is not None
        assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, HOME.alt_m + 1.5).result == 0
        assert c.recv("HEARTBEAT", 30.0, lambda m: m.custom_mode == HOLD) is not None, "take-off not done"
        lat, lon, _ = enu_to_wgs84(np.array([2.0, 0.0, 0.0]), HOME)
        c.send(c.mav.command_int_encode(1, 1, 6, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, math.nan,
                                        int(round(lat * 1e7)), int(round(lon * 1e7)), 1.5))
        assert c.recv("COMMAND_ACK", 3.0, lambda m: m.command == M.MAV_CMD_DO_REPOSITION).result == 0
        t_end = time.monotonic() + 20
        while time.monotonic() < t_end and abs(_pos(v)[0] - 2.0) > 0.15:
            c.recv("NONE", 0.2)
        assert abs(_pos(v)[0] - 2.0) <= 0.15
        yield v, c, hb
    finally:
        hb.close()
        v.close()
        c.sock.close()


def _pos(v) -> np.ndarray:
    with v.lock:
        s = v.driver.state
        return np.array([s.pos_true[0], s.pos_true[1], s.h_agl_true, s.t])


def _set(c: Client, name: str, value: float) -> None:
    c.send(c.mav.param_set_encode(1, 1, name.encode(), value, 9))
    assert c.recv("PARAM_VALUE", 3.0, lambda m: m.param_id == name) is not None


def _silence(v, c: Client, hb: Heartbeats, sim_s: float) -> tuple[list, list]:
    """Stop the heartbeats for sim_s [s simulated]; the (x, y, h, t) samples and STATUSTEXTs seen meanwhile."""
    hb.on.clear()
    t0 = _pos(v)[3]
    samples, texts = [], []
    t_end = time.monotonic() + 4 * sim_s / SPEEDUP + 10
    while time.monotonic() < t_end and _pos(v)[3] < t0 + sim_s:
        m = c.recv("STATUSTEXT", 0.05)
        if m is not None:
            texts.append(m.text)
        samples.append(_pos(v))
    return samples, texts


@pytest.mark.parametrize("action", [0, 1, 2, 3])
def test_data_link_loss(flying, action):
    v, c, hb = flying
    _set(c, "NAV_DLL_ACT", action)
    p0 = _pos(v)
    samples, texts = _silence(v, c, hb, LOSS_T + 5.0)
    s = np.array(samples)
    late = s[s[:, 3] > p0[3] + LOSS_T + 0.5]
    hbm = c.recv("HEARTBEAT", 3.0)
    assert hbm is not None
    if action == 0:
        assert hbm.custom_mode == HOLD and not any("lost" in t for t in texts), texts
        assert np.max(np.hypot(s[:, 0] - p0[0], s[:, 1] - p0[1])) < 0.3 and np.min(s[:, 2]) > 1.2
        return
    assert any("data link lost" in t for t in texts), texts
    if action == 1:
        assert hbm.custom_mode == HOLD
        assert np.max(np.hypot(late[:, 0] - p0[0], late[:, 1] - p0[1])) < 0.3 and np.min(late[:, 2]) > 1.2
        # the link comes back: the mode stays, commands are accepted again
        hb.on.set()
        assert c.recv("STATUSTEXT", 5.0, lambda m: "regained" in m.text) is not None
        assert c.recv("HEARTBEAT", 3.0).custom_mode == HOLD
        assert c.command(M.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan).result == 0
        assert c.recv("HEARTBEAT", 3.0, lambda m: m.custom_mode == LAND) is not None
    elif action == 2:
        assert hbm.custom_mode in (RTL, LAND)
        d = np.hypot(late[:, 0], late[:, 1])
        assert d[-1] < p0[0] - 1.0, d  # flying home from 2 m east
        assert c.recv("HEARTBEAT", 30.0, lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED) is not None
        p = _pos(v)
        assert math.hypot(p[0], p[1]) < 0.3 and p[2] < 0.3  # landed at home
    else:
        assert np.min(late[:, 2]) < 0.5 and np.all(np.diff(late[:, 2]) < 0.02)  # descends
        assert np.max(np.hypot(late[:, 0] - p0[0], late[:, 1] - p0[1])) < 0.3  # where it was
        hbm = c.recv("HEARTBEAT", 30.0, lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        assert hbm is not None, "not landed"
        assert _pos(v)[2] < 0.3
    assert v.counters.handler_errors == 0


def test_failsafe_unit_timing():
    """Never heard: nothing; silence up to COM_DL_LOSS_T: nothing; then the action once; back: announced."""
    params = ParamTable(default_params(cruise_speed=1, takeoff_alt=2, rtl_alt=5, acc_rad=0.3, land_speed=0.5, acc_hor=0.5))
    assert params.get("COM_DL_LOSS_T") == 10 and params.get("NAV_DLL_ACT") == 0  # PX4 defaults
    params.set_from_wire(params.find("NAV_DLL_ACT", -1), 2, 9)
    fs = DataLinkFailsafe(params)
    assert fs.update(100.0, True, False) is None
    fs.heard(1.0)
    assert fs.update(11.0, True, False) is None
    ev = fs.update(11.01, True, False)
    assert ev is not None and ev.action == 2 and "return" in ev.text
    assert fs.update(20.0, True, False) is None  # once per loss
    fs.heard(21.0)
    ev = fs.update(21.0, True, False)
    assert ev is not None and ev.action is None and "regained" in ev.text
    assert fs.update(40.0, True, True).action is None  # already landing: announced, no action
    fs.heard(50.0)
    fs.update(50.0, False, False)
    assert fs.update(70.0, False, False) is None  # on the ground: nothing
