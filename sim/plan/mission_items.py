"""MAVLink mission of one battery flight of a `SurveyPlan`: commands, MISSION_ITEM_INT messages, JSON dump.

The mission (one per battery flight): NAV_TAKEOFF to the plan height above home, DO_CHANGE_SPEED to the survey
ground speed, two NAV_WAYPOINTs per sweep (its start and its end, run-out margins included; the autopilot
flies the turn from one sweep's end to the next one's start), then NAV_RETURN_TO_LAUNCH (or NAV_LAND at home).

Altitude frame: MAV_FRAME_GLOBAL_RELATIVE_ALT (3, height above the home/take-off point) by default: over the
flat test sites of the seeds that is the height above ground, and every autopilot flies it without terrain
data. `altitude_frame="terrain"` writes MAV_FRAME_GLOBAL_TERRAIN_ALT (10, above the terrain model: true AGL
over sloped ground, but the autopilot needs terrain data or a rangefinder-based terrain estimate to fly it).
The non-INT frame numbers are used with MISSION_ITEM_INT as MAVLink recommends (the *_INT frames are
deprecated).

Heading (NAV_WAYPOINT param 4, degrees clockwise from north): `heading="fixed"` (the default, sim.plan.heading)
holds `fixed_yaw_deg` on every sweep; "nose-forward" gives 0 on forward sweeps (heading +y = north) and 180 on
backward ones, matching the CMP-order flip of sim.plan.sweep_patterns.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pymavlink import mavutil

from gprsar.geodesy import GeoPoint, enu_to_wgs84
from sim.plan.heading import DEFAULT_HEADING, Heading, check_heading
from sim.plan.survey_plan import SurveyPlan

MAV = mavutil.mavlink
# MAVLink's numbers, from pymavlink's dialect (their one owner)
CMD_NAV_WAYPOINT = MAV.MAV_CMD_NAV_WAYPOINT
CMD_NAV_RETURN_TO_LAUNCH = MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH
CMD_NAV_LAND = MAV.MAV_CMD_NAV_LAND
CMD_NAV_TAKEOFF = MAV.MAV_CMD_NAV_TAKEOFF
CMD_DO_CHANGE_SPEED = MAV.MAV_CMD_DO_CHANGE_SPEED
FRAME_GLOBAL = MAV.MAV_FRAME_GLOBAL
FRAME_MISSION = MAV.MAV_FRAME_MISSION
FRAME_GLOBAL_RELATIVE_ALT = MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT
FRAME_GLOBAL_TERRAIN_ALT = MAV.MAV_FRAME_GLOBAL_TERRAIN_ALT
ALTITUDE_FRAMES = {"relative": FRAME_GLOBAL_RELATIVE_ALT, "terrain": FRAME_GLOBAL_TERRAIN_ALT}
SPEED_TYPE_GROUND = 1.0  # DO_CHANGE_SPEED param 1


@dataclass(frozen=True)
class MissionCommand:
    """One mission item: MAV_CMD, MAV_FRAME and the 7 params (param5/6/7 = lat deg, lon deg, alt m if global)."""

    command: int
    frame: int
    params: tuple[float, float, float, float, float, float, float]
    autocontinue: bool = True

    @property
    def has_position(self) -> bool:
        """True if params 5-7 are a global position (lat, lon, alt)."""
        return self.frame in (FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_TERRAIN_ALT)


def flight_indices(plan: SurveyPlan) -> list[int]:
    """Battery flight numbers present in the plan, in order."""
    return sorted({s.flight for s in plan.sweeps})


def mission_commands(plan: SurveyPlan, home: GeoPoint, *, flight: int | None = None,
                     altitude_frame: str = "relative", acceptance_radius: float = 0.2,
                     heading: Heading = DEFAULT_HEADING, fixed_yaw_deg: float = 0.0,
                     end: str = "rtl") -> list[MissionCommand]:
    """Mission commands of battery flight `flight` (None: the only flight of the plan); units m, deg, m/s."""
    if altitude_frame not in ALTITUDE_FRAMES:
        raise ValueError(f"altitude_frame must be one of {sorted(ALTITUDE_FRAMES)}, got {altitude_frame!r}")
    check_heading(heading)
    if end not in ("rtl", "land"):
        raise ValueError(f"end must be 'rtl' or 'land', got {end!r}")
    if not acceptance_radius > 0:
        raise ValueError(f"acceptance_radius must be > 0 m, got {acceptance_radius}")
    if not plan.sweeps:
        raise ValueError("SurveyPlan has no sweeps")
    flights = flight_indices(plan)
    if flight is None:
        if len(flights) > 1:
            raise ValueError(f"plan has {len(flights)} battery flights {flights}; pass flight=<index>")
        flight = flights[0]
    sweeps = [s for s in plan.sweeps if s.flight == flight]
    if not sweeps:
        raise ValueError(f"plan has no sweeps in flight {flight}; flights are {flights}")
    frame = ALTITUDE_FRAMES[altitude_frame]
    h = plan.height_agl
    nan = math.nan
    cmds = [MissionCommand(CMD_NAV_TAKEOFF, frame, (0.0, 0.0, 0.0, nan, home.lat_deg, home.lon_deg, h)),
            MissionCommand(CMD_DO_CHANGE_SPEED, FRAME_MISSION, (SPEED_TYPE_GROUND, plan.speed, -1.0, 0, 0, 0, 0))]
    pts = []
    for s in sweeps:
        pts += [(s.x, s.y_start, s.direction), (s.x, s.y_end, s.direction)]
    enu = np.array([(x, y, h) for x, y, _ in pts])
    lla = enu_to_wgs84(enu, home)
    for (_, _, d), (lat, lon, _) in zip(pts, lla):
        yaw = fixed_yaw_deg if heading == "fixed" else (0.0 if d > 0 else 180.0)
        cmds.append(MissionCommand(CMD_NAV_WAYPOINT, frame,
                                   (0.0, acceptance_radius, plan.turn_radius, yaw, float(lat), float(lon), h)))
    if end == "rtl":
        cmds.append(MissionCommand(CMD_NAV_RETURN_TO_LAUNCH, FRAME_MISSION, (0, 0, 0, 0, 0, 0, 0)))
    else:
        cmds.append(MissionCommand(CMD_NAV_LAND, frame, (0.0, 0.0, 0.0, nan, home.lat_deg, home.lon_deg, 0.0)))
    return cmds


def sweep_items(plan: SurveyPlan, *, flight: int | None = None) -> dict[int, tuple[int, int]]:
    """Mission item number of each sweep's end waypoint -> (sweep index, direction) in `mission_commands`'s
    layout (0 take-off, 1 speed, then a start and an end waypoint per sweep): while that item is the current one
    the vehicle flies the sweep (the bench labels its A-scans with it)."""
    flights = flight_indices(plan)
    f = flights[0] if flight is None and len(flights) == 1 else flight
    if f not in flights:
        raise ValueError(f"plan has battery flights {flights}; pass flight=<index>")
    sweeps = [s for s in plan.sweeps if s.flight == f]
    return {3 + 2 * j: (s.index, s.direction) for j, s in enumerate(sweeps)}


def _msg_cls():
    return MAV.MAVLink_mission_item_int_message


def _has_mission_type() -> bool:
    return "mission_type" in _msg_cls().fieldnames


def mission_item_int_messages(commands: list[MissionCommand], *, target_system: int = 1,
                              target_component: int = 1, home: GeoPoint | None = None):
    """MISSION_ITEM_INT messages for `commands`, seq 0.. (with `home`: ArduPilot's home item first at seq 0)."""
    cmds = list(commands)
    if home is not None:
        cmds.insert(0, MissionCommand(CMD_NAV_WAYPOINT, FRAME_GLOBAL,
                                      (0, 0, 0, 0, home.lat_deg, home.lon_deg, home.alt_m)))
    out = []
    for seq, c in enumerate(cmds):
        p = [float(v) for v in c.params]
        if c.has_position:
            x, y = int(round(p[4] * 1e7)), int(round(p[5] * 1e7))
        else:
            x, y = int(round(p[4])), int(round(p[5]))
        args = [target_system, target_component, seq, c.frame, c.command, 1 if seq == 0 else 0,
                1 if c.autocontinue else 0, p[0], p[1], p[2], p[3], x, y, p[6]]
        if _has_mission_type():
            args.append(MAV.MAV_MISSION_TYPE_MISSION)
        out.append(_msg_cls()(*args))
    return out


_FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3", "param4",
           "x", "y", "z")


def messages_to_json(messages) -> str:
    """JSON list of the MISSION_ITEM_INT fields (NaN params as null)."""
    rows = []
    for m in messages:
        row = {}
        for k in _FIELDS:
            v = getattr(m, k)
            row[k] = None if isinstance(v, float) and math.isnan(v) else v
        row["target_system"], row["target_component"] = m.target_system, m.target_component
        rows.append(row)
    return json.dumps({"type": "MISSION_ITEM_INT", "items": rows}, indent=1)


def messages_from_json(text: str):
    """MISSION_ITEM_INT messages from messages_to_json output (clear errors for malformed input)."""
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"mission items JSON is not valid JSON: {e}") from None
    if not isinstance(d, dict) or d.get("type") != "MISSION_ITEM_INT" or not isinstance(d.get("items"), list):
        raise ValueError("mission items JSON must be an object with type 'MISSION_ITEM_INT' and a list 'items'")
    out = []
    for i, row in enumerate(d["items"]):
        missing = [k for k in _FIELDS if k not in row]
        if missing:
            raise ValueError(f"mission item {i} lacks {missing}")
        if row["seq"] != i:
            raise ValueError(f"mission item {i} has seq {row['seq']}; sequence numbers must be 0, 1, 2, ...")
        p = [math.nan if row[f"param{k}"] is None else float(row[f"param{k}"]) for k in range(1, 5)]
        args = [int(row.get("target_system", 1)), int(row.get("target_component", 1)), i, int(row["frame"]),
                int(row["command"]), int(row["current"]), int(row["autocontinue"]), *p, int(row["x"]),
                int(row["y"]), float(row["z"])]
        if _has_mission_type():
            args.append(MAV.MAV_MISSION_TYPE_MISSION)
        out.append(_msg_cls()(*args))
    return out


def write_mission_items(path: str | Path, plan: SurveyPlan, home: GeoPoint, *, flight: int | None = None,
                        **kwargs) -> list:
    """Write the MISSION_ITEM_INT JSON of one flight to `path`; returns the messages."""
    msgs = mission_item_int_messages(mission_commands(plan, home, flight=flight, **kwargs))
    Path(path).write_text(messages_to_json(msgs))
    return msgs
