"""MISSION_ITEM_INT items -> guidance legs (local ENU, heights above ground) around the scenario's home.

Positions: lat/lon (1e7 deg) -> local ENU via gprsar.geodesy with the home GeoPoint (the ENU origin).
Heights: MAV_FRAME_GLOBAL_RELATIVE_ALT (3) and GLOBAL_TERRAIN_ALT (10) are both flown as height above the
ground (the twin follows the terrain with its rangefinder; over flat ground the two are the same); GLOBAL (0,
AMSL) is taken relative to the home altitude. Heading (param4, deg clockwise from north) -> ENU yaw through
hil.frames. An ArduPilot-style mission (seq 0 a NAV_WAYPOINT in frame GLOBAL: the home position) skips item 0.
Unsupported commands are skipped (logged); they are still stored and read back by the mission server.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as M

from gprsar.geodesy import GeoPoint, wgs84_to_enu
from hil.frames import ned_to_enu
from sim.flight.guidance import Leg

logger = logging.getLogger(__name__)

# the global frames (and their *_INT forms) whose x, y are lat, lon
GLOBAL_FRAMES = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT,
                 M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)


@dataclass(frozen=True)
class Item:
    """The fields of one stored MISSION_ITEM_INT (x, y in 1e7 deg for global frames, z in m)."""

    seq: int
    frame: int
    command: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float

    @staticmethod
    def from_msg(m) -> "Item":
        """From a MISSION_ITEM_INT (or MISSION_ITEM: float lat/lon degrees) message."""
        x, y = m.x, m.y
        if m.get_type() == "MISSION_ITEM" and m.frame in GLOBAL_FRAMES:
            x, y = int(round(m.x * 1e7)), int(round(m.y * 1e7))
        return Item(int(m.seq), int(m.frame), int(m.command), int(m.autocontinue), float(m.param1),
                    float(m.param2), float(m.param3), float(m.param4), int(x), int(y), float(m.z))


def heading_to_yaw(heading_deg: float) -> float:
    """ENU yaw [rad] of a heading [deg clockwise from north] (nan stays nan)."""
    if not math.isfinite(heading_deg):
        return math.nan
    h = math.radians(heading_deg)
    e = ned_to_enu(np.array([math.cos(h), math.sin(h), 0.0]))
    return math.atan2(float(e[1]), float(e[0]))


def yaw_to_heading(yaw_enu: float) -> float:
    """Heading [deg clockwise from north, 0..360) of an ENU yaw [rad]."""
    return math.degrees(math.pi / 2 - yaw_enu) % 360.0


def _xy(item: Item, home: GeoPoint) -> tuple[float, float]:
    if item.frame not in GLOBAL_FRAMES or (item.x == 0 and item.y == 0):
        return math.nan, math.nan
    lat, lon = item.x * 1e-7, item.y * 1e-7
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        return math.nan, math.nan
    e = wgs84_to_enu(np.array([lat, lon, home.alt_m]), home)
    return float(e[0]), float(e[1])


def _h(item: Item, home: GeoPoint) -> float:
    if not math.isfinite(item.z) or item.frame not in GLOBAL_FRAMES:
        return math.nan
    return item.z - home.alt_m if item.frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT) else item.z


def is_home_item(items: list[Item]) -> bool:
    """True for an ArduPilot-style mission whose item 0 is the home position."""
    return len(items) > 1 and items[0].command == M.MAV_CMD_NAV_WAYPOINT and items[0].frame == M.MAV_FRAME_GLOBAL


def items_to_legs(items: list[Item], home: GeoPoint) -> list[Leg]:
    """Guidance legs of a stored mission (each carries its item's seq)."""
    legs = []
    for it in items[1:] if is_home_item(items) else items:
        c = it.command
        if c in (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_NAV_LOITER_UNLIM):
            x, y = _xy(it, home)
            kind = "waypoint" if c == M.MAV_CMD_NAV_WAYPOINT else "loiter"
            hold = it.param1 if c != M.MAV_CMD_NAV_LOITER_UNLIM else math.inf
            radius = it.param2 if c == M.MAV_CMD_NAV_WAYPOINT and it.param2 > 0 else math.nan
            yaw = heading_to_yaw(it.param4) if c == M.MAV_CMD_NAV_WAYPOINT else math.nan
            legs.append(Leg(kind, x, y, _h(it, home), radius, max(hold, 0.0) if math.isfinite(hold) else hold,
                            yaw, seq=it.seq))
        elif c == M.MAV_CMD_NAV_TAKEOFF:
            legs.append(Leg("takeoff", h_agl=_h(it, home), yaw=heading_to_yaw(it.param4), seq=it.seq))
        elif c == M.MAV_CMD_NAV_LAND:
            x, y = _xy(it, home)
            legs.append(Leg("land", x, y, seq=it.seq))
        elif c == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            legs.append(Leg("rtl", seq=it.seq))
        elif c == M.MAV_CMD_DO_CHANGE_SPEED:
            legs.append(Leg("speed", speed=it.param2 if it.param2 > 0 else math.nan, seq=it.seq))
        else:
            logger.info("mission item %d: command %d is not flown by the twin (skipped)", it.seq, c)
    return legs
