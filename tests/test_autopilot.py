"""sim.flight.autopilot and sim.flight.mission_flight: command rules, the command log and its replay, an
offline mission from take-off to the automatic disarm after landing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hil.twin.build import build_autopilot
from sim.flight.autopilot import Command, Result
from sim.flight.guidance import Leg
from sim.flight.mission_flight import fly_commands, fly_mission
from tests.twin_helpers import twin_setup

pytestmark = pytest.mark.timeout(300)


@pytest.fixture()
def ap():
    return build_autopilot(twin_setup(seed=1, wind_speed=2.0))


def test_command_rules(ap):
    assert ap.set_mode("MISSION") == Result.DENIED  # no mission
    assert ap.takeoff() == Result.DENIED and ap.rtl() == Result.DENIED  # disarmed
    assert ap.goto(1.0, 1.0) == Result.DENIED
    assert ap.set_mode("ACRO") == Result.UNSUPPORTED
    assert ap.arm() == Result.ACCEPTED and ap.armed
    assert ap.takeoff(1.5) == Result.ACCEPTED and ap.mode == "TAKEOFF"
    fly_commands(ap, [], ap.steps + 300)
    assert ap.guidance.mode == "TAKEOFF" and not ap.guidance.landed
    assert ap.disarm() == Result.DENIED and ap.armed  # in the air, not forced
    with pytest.raises(ValueError, match="no field"):
        ap.configure({"takeoff_agl": 2.0, "warp_speed": 9.0})
    assert ap.guidance.config.takeoff_agl != 2.0  # nothing applied from a bad set
    names = [c.name for c in ap.commands]
    assert names[:4] == ["set_mode", "takeoff", "rtl", "goto"] and names.count("arm") == 1
    assert next(c.step for c in ap.commands if c.name == "disarm") == 300


def test_replay_reproduces_the_flight_step_for_step(ap):
    legs = [Leg("takeoff", h_agl=1.5, seq=0), Leg("waypoint", 0.0, 3.0, 1.5, seq=1),
            Leg("waypoint", 2.0, 3.0, 1.5, seq=2)]
    cmds = [Command(0, "set_mission", (legs,)), Command(10, "arm", (False,)), Command(10, "set_mode", ("MISSION",)),
            Command(1500, "set_speed", (0.5,)), Command(2200, "land", (math.nan, math.nan))]
    a = fly_commands(ap, cmds, 2600)
    assert [c.step for c in ap.commands] == [0, 10, 10, 1500, 2200]
    b = fly_commands(build_autopilot(twin_setup(seed=1, wind_speed=2.0)), ap.commands, 2600)
    assert np.array_equal(a.pos_true_enu, b.pos_true_enu) and a.mode == b.mode
    c = fly_commands(build_autopilot(twin_setup(seed=1, wind_speed=2.0)),
                     [Command(x.step + (100 if x.name == "arm" else 0), x.name, x.args) for x in ap.commands], 2600)
    assert np.abs(c.pos_true_enu - a.pos_true_enu).max() > 0.05  # when a command lands matters
    with pytest.raises(ValueError, match="step"):
        fly_commands(ap, [Command(5, "rtl", ())], ap.steps + 10)


def test_offline_mission_lands_and_disarms(ap):
    legs = [Leg("takeoff", h_agl=1.5, seq=0), Leg("speed", speed=1.0, seq=1),
            Leg("waypoint", 0.0, 4.0, 1.5, acceptance_radius=0.2, seq=2),
            Leg("waypoint", 1.0, 4.0, 1.5, acceptance_radius=0.2, seq=3), Leg("rtl", seq=4)]
    tr = fly_mission(ap, legs, max_time_s=200.0)
    assert not ap.armed and ap.guidance.landed and not tr.armed[-1]
    assert ap.pop_events() == ["Landing detected, disarmed"]
    assert tr.t[-1] < 199.0, "the mission did not finish"
    # every waypoint passed within its acceptance radius (true position, light wind)
    for x, y in ((0.0, 4.0), (1.0, 4.0)):
        assert np.hypot(tr.pos_true_enu[:, 0] - x, tr.pos_true_enu[:, 1] - y).min() < 0.25
    assert tr.h_agl_true.max() < ap.guidance.config.rtl_agl + 0.3  # RTL climbs to its return height, no more
    assert np.hypot(*tr.pos_true_enu[-1, :2]) < 0.3  # back home
    assert set(tr.mission_seq[tr.armed]) >= {0, 2, 3, 4}


def test_command_log_file_and_replay_to_a_flight_log(ap, tmp_path):
    """A command log written to a file and read back flies the same flight; replay_flight_log records it as
    the offline chain's FlightLog (truth, estimate, RTK fixes, sweep labels from the mission item flown)."""
    from sim.flight.command_log import CommandLogError, read_command_log, write_command_log
    from sim.flight.mission_flight import replay_flight_log

    legs = [Leg("takeoff", h_agl=1.5, seq=0), Leg("waypoint", 0.0, 2.0, 1.5, seq=1),
            Leg("waypoint", 1.0, 2.0, 1.5, hold_s=math.inf, seq=2)]
    cmds = [Command(0, "set_mission", (legs,)), Command(10, "arm", (False,)), Command(10, "set_mode", ("MISSION",)),
            Command(1700, "land", (math.nan, math.nan))]
    a = fly_commands(ap, cmds, 2400)
    path = tmp_path / "commands.jsonl"
    assert write_command_log(path, ap.commands) == 4
    back = read_command_log(path)
    assert [(c.step, c.name) for c in back] == [(c.step, c.name) for c in ap.commands]
    assert isinstance(back[0].args[0][2], Leg) and back[0].args[0][2].hold_s == math.inf
    log = replay_flight_log(build_autopilot(twin_setup(seed=1, wind_speed=2.0)), back, {1: (0, 1), 2: (1, -1)},
                            planned_height_agl=1.5, planned_speed=0.5, max_time_s=60.0)
    n = min(log.t.size, a.t.size)
    assert n > 1500 and np.array_equal(log.pos_enu[:n], a.pos_true_enu[:n])  # the same flight, to the bit
    assert np.array_equal(log.est_pos_enu[:n], a.pos_est_enu[:n])
    assert set(np.unique(log.sweep)) == {-1, 0, 1}  # the two legs labelled as sweeps, the rest off them
    assert np.all(log.sweep[a.mission_seq[:n] == 1] == 0) and np.all(log.direction[a.mission_seq[:n] == 2] == -1)
    assert log.rtk_t_meas.size > 100 and np.all(np.isfinite(log.rtk_pos_enu))
    assert log.t.size < 6000  # stopped once landed and disarmed, not at max_time_s
    path.write_text(path.read_text() + '{"step": -3, "name": "arm", "args": []}\n')
    with pytest.raises(CommandLogError, match=":5:"):
        read_command_log(path)


def test_scenario_acceleration_limit_reaches_the_twin_guidance():
    """flight.accel_max of a scenario is what the twin's guidance flies (and what a replay flies), as the
    offline reference does; an explicit GuidanceConfig is copied, never mutated."""
    import dataclasses

    from hil.twin.core_factory import scenario_twin_setup
    from scenarios.schema import load_scenario
    from sim.flight.guidance import GuidanceConfig

    s = load_scenario("scenarios/regress-small.toml", {"flight.accel_max": 0.8})
    setup = scenario_twin_setup(s)
    assert setup.accel_max == 0.8
    assert build_autopilot(setup).guidance.config.accel_max == 0.8
    given = GuidanceConfig(accel_max=0.3)
    ap = build_autopilot(dataclasses.replace(setup), given)
    assert ap.guidance.config.accel_max == 0.3 and ap.guidance.config is not given and given.ground_agl == 0.13
