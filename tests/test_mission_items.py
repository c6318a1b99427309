"""MAVLink mission of a SurveyPlan: commands, MISSION_ITEM_INT messages, JSON dump."""

import json
import math

import numpy as np
import pytest
from pymavlink import mavutil

from gprsar.geodesy import GeoPoint, wgs84_to_enu
from gprsar.radar.array_presets import array_preset
from sim.plan.battery import BatterySpec
from sim.plan.mission_items import (messages_from_json, messages_to_json, mission_commands, mission_item_int_messages,
                                    sweep_items, write_mission_items)
from sim.plan.sweep_patterns import plan_survey

A3X4 = array_preset("array-3x4")
HOME = GeoPoint(40.65, -3.70, 700.0)
PLAN = plan_survey((0.0, 1.2, 0.0, 4.0), "U-20", A3X4, 1.5, 0.5)


def test_command_sequence():
    cmds = mission_commands(PLAN, HOME, heading="nose-forward")
    codes = [c.command for c in cmds]
    n = len(PLAN.sweeps)
    assert codes == [22, 178] + [16] * (2 * n) + [20]
    assert cmds[0].params[6] == 1.5 and cmds[0].frame == 3
    assert cmds[1].params[:2] == (1.0, 0.5) and cmds[1].frame == 2
    wps = cmds[2:-1]
    lla = np.array([c.params[4:7] for c in wps])
    enu = wgs84_to_enu(np.column_stack([lla[:, :2], np.full(len(lla), HOME.alt_m)]), HOME)
    expect = np.array([(s.x, y) for s in PLAN.sweeps for y in (s.y_start, s.y_end)])
    assert np.max(np.abs(enu[:, :2] - expect)) < 0.01
    assert [c.params[3] for c in wps] == [0.0 if s.direction > 0 else 180.0 for s in PLAN.sweeps for _ in (0, 1)]


def test_sweep_items_name_each_sweeps_end_waypoint():
    cmds = mission_commands(PLAN, HOME)
    items = sweep_items(PLAN)
    assert sorted(items) == list(range(3, 3 + 2 * len(PLAN.sweeps), 2))
    for seq, (k, d) in items.items():
        s = PLAN.sweeps[k]
        lat, lon = cmds[seq].params[4:6]
        e = wgs84_to_enu(np.array([[lat, lon, HOME.alt_m]]), HOME)[0]
        assert abs(e[0] - s.x) < 0.01 and abs(e[1] - s.y_end) < 0.01 and d == s.direction
    with pytest.raises(ValueError, match="flight"):
        sweep_items(PLAN, flight=5)


def test_fixed_heading_and_land():
    cmds = mission_commands(PLAN, HOME, heading="fixed", fixed_yaw_deg=90.0, end="land")
    assert {c.params[3] for c in cmds if c.command == 16} == {90.0}
    assert cmds[-1].command == 21 and cmds[-1].params[4:6] == (HOME.lat_deg, HOME.lon_deg)
    # the default heading is fixed (sim.plan.heading), yaw fixed_yaw_deg = 0 on every sweep
    assert {c.params[3] for c in mission_commands(PLAN, HOME) if c.command == 16} == {0.0}


def test_messages_seq_and_fields():
    cmds = mission_commands(PLAN, HOME)
    msgs = mission_item_int_messages(cmds)
    assert [m.seq for m in msgs] == list(range(len(cmds)))
    assert [m.command for m in msgs] == [c.command for c in cmds]
    assert [m.current for m in msgs] == [1] + [0] * (len(msgs) - 1)
    assert all(m.autocontinue == 1 for m in msgs)
    for m, c in zip(msgs, cmds):
        assert m.get_type() == "MISSION_ITEM_INT"
        assert m.frame == c.frame
        if c.has_position:
            assert m.x == round(c.params[4] * 1e7) and m.y == round(c.params[5] * 1e7)
            assert m.z == pytest.approx(c.params[6])
        else:
            assert m.x == 0 and m.y == 0


def test_ardupilot_home_item():
    msgs = mission_item_int_messages(mission_commands(PLAN, HOME), home=HOME)
    assert msgs[0].command == 16 and msgs[0].frame == 0 and msgs[0].z == pytest.approx(HOME.alt_m)
    assert msgs[1].command == 22 and [m.seq for m in msgs] == list(range(len(msgs)))


def test_messages_pack_and_parse():
    msgs = mission_item_int_messages(mission_commands(PLAN, HOME))
    tx = mavutil.mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    rx = mavutil.mavlink.MAVLink(None)
    for m in msgs[:4]:
        buf = m.pack(tx)
        got = rx.parse_buffer(buf)
        assert got and got[0].get_type() == "MISSION_ITEM_INT"
        assert (got[0].seq, got[0].command, got[0].x, got[0].y) == (m.seq, m.command, m.x, m.y)


def test_json_round_trip(tmp_path):
    msgs = write_mission_items(tmp_path / "items.json", PLAN, HOME)
    text = (tmp_path / "items.json").read_text()
    d = json.loads(text)
    assert d["type"] == "MISSION_ITEM_INT" and d["items"][0]["param4"] is None  # NaN yaw -> null
    back = messages_from_json(text)
    for a, b in zip(msgs, back):
        for k in ("seq", "frame", "command", "current", "autocontinue", "x", "y", "z", "param1", "param2"):
            assert getattr(a, k) == getattr(b, k)
        assert (math.isnan(a.param4) and math.isnan(b.param4)) or a.param4 == b.param4


@pytest.mark.parametrize("text, msg", [
    ("[1, 2", "not valid JSON"),
    ('{"type": "X", "items": []}', "MISSION_ITEM_INT"),
    ('{"type": "MISSION_ITEM_INT", "items": [{"seq": 0}]}', "lacks"),
])
def test_json_errors(text, msg):
    with pytest.raises(ValueError, match=msg):
        messages_from_json(text)


def test_json_seq_gap():
    d = json.loads(messages_to_json(mission_item_int_messages(mission_commands(PLAN, HOME))))
    d["items"][2]["seq"] = 7
    with pytest.raises(ValueError, match="seq"):
        messages_from_json(json.dumps(d))


def test_flights_select_sweeps():
    plan = plan_survey((0.0, 4.5, 0.0, 12.0), "U-20", A3X4, 1.5, 0.5,
                       battery=BatterySpec(capacity_wh=120.0, hover_power_w=900.0))
    with pytest.raises(ValueError, match="flight"):
        mission_commands(plan, HOME)
    total = 0
    for k in sorted({s.flight for s in plan.sweeps}):
        cmds = mission_commands(plan, HOME, flight=k)
        total += sum(c.command == 16 for c in cmds) // 2
    assert total == len(plan.sweeps)
    with pytest.raises(ValueError, match="no sweeps in flight 99"):
        mission_commands(plan, HOME, flight=99)


@pytest.mark.parametrize("kwargs, msg", [(dict(altitude_frame="amsl"), "altitude_frame"),
                                         (dict(heading="sideways"), "heading"), (dict(end="hover"), "end"),
                                         (dict(acceptance_radius=0.0), "acceptance_radius")])
def test_bad_options(kwargs, msg):
    with pytest.raises(ValueError, match=msg):
        mission_commands(PLAN, HOME, **kwargs)
