"""Pre-flight checks that refuse an unsafe mission before anything is sent to the vehicle.

Checks (all run, every failure reported): geofence (each positional item inside the survey area's local ENU
bounds widened by a margin), AGL of relative/terrain-frame items within [min, max] m, DO_CHANGE_SPEED speeds
within [min, max] m/s, battery energy (required <= capacity x (1 - reserve) [Wh], the survey planner's reserve),
RTK fixed at the start (latest GPS_RAW_INT fix_type == GPS_FIX_TYPE_RTK_FIXED). Item lat/lon (degE7) become local
ENU through hil.mavlink.geo.item_enu, on the project's one geodesy (gprsar.geodesy, WGS84, home as origin).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from gprsar.geodesy import GeoPoint
from hil.mavlink.connection import MAV
from hil.mavlink.geo import item_enu
from hil.mavlink.mission_upload import item_dict

logger = logging.getLogger(__name__)

GLOBAL_FRAMES = {MAV.MAV_FRAME_GLOBAL, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV.MAV_FRAME_GLOBAL_TERRAIN_ALT,
                 MAV.MAV_FRAME_GLOBAL_INT, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}
AGL_FRAMES = {3, 6, 10, 11}  # heights above home / terrain
AGL_COMMANDS = {16, 17, 18, 19, 22, 31, 82}  # WAYPOINT, LOITER_*, TAKEOFF, LOITER_TO_ALT, SPLINE_WAYPOINT
RTK_FIXED = MAV.GPS_FIX_TYPE_RTK_FIXED  # 6


@dataclass(frozen=True)
class SurveyArea:
    """Survey area as local ENU bounds [m] around `home`, with a geofence `margin_m` [m] on each side."""

    home: GeoPoint
    east_min: float
    east_max: float
    north_min: float
    north_max: float
    margin_m: float = 10.0

    def contains(self, east: float, north: float) -> bool:
        """True if (east, north) [m] lies within the bounds widened by the margin."""
        m = self.margin_m
        return (self.east_min - m <= east <= self.east_max + m) and (self.north_min - m <= north <= self.north_max + m)


@dataclass(frozen=True)
class Limits:
    """Flight limits: AGL [m], ground speed [m/s], battery reserve fraction of the capacity kept unused."""

    agl_min_m: float = 1.0
    agl_max_m: float = 30.0
    speed_min_ms: float = 0.2
    speed_max_ms: float = 5.0
    battery_reserve: float = 0.2


@dataclass(frozen=True)
class CheckFailure:
    """One failed check: its name, the item seq (None: the whole mission) and the reason."""

    check: str
    reason: str
    seq: int | None = None

    def __str__(self) -> str:
        where = "" if self.seq is None else f" (item {self.seq})"
        return f"{self.check}{where}: {self.reason}"


@dataclass
class PreflightReport:
    """Every failed pre-flight check of a mission."""

    failures: list[CheckFailure] = field(default_factory=list)
    checked: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True if no check failed."""
        return not self.failures

    def reasons(self, check: str | None = None) -> list[str]:
        """Failure texts (of one check, or all)."""
        return [str(f) for f in self.failures if check is None or f.check == check]

    def __str__(self) -> str:
        if self.ok:
            return f"pre-flight OK ({', '.join(self.checked)})"
        return "pre-flight REFUSED:\n" + "\n".join(f"  - {f}" for f in self.failures)


class PreflightError(RuntimeError):
    """The mission is unsafe; `report` holds every reason."""

    def __init__(self, report: PreflightReport):
        self.report = report
        super().__init__(str(report))


def _is_home_item(d: Mapping[str, Any]) -> bool:
    # ArduPilot's item 0 is home (frame GLOBAL, NAV_WAYPOINT); the autopilot overwrites it with its own home
    return d["seq"] == 0 and d["frame"] == 0 and d["command"] == 16


def check_mission(items: Sequence[Mapping[str, Any] | Any], area: SurveyArea, limits: Limits = Limits(), *,
                  required_wh: float | None = None, available_wh: float | None = None,
                  gps_raw: Any | None = None) -> PreflightReport:
    """Run every check on the mission (energies in Wh; gps_raw: the latest GPS_RAW_INT or a fix_type int)."""
    rep = PreflightReport(checked=["geofence", "agl", "speed", "battery", "rtk"])
    ds = [item_dict(i) for i in items]
    if not ds:
        rep.failures.append(CheckFailure("mission", "the mission is empty"))
    for d in ds:
        s, cmd, frame = d["seq"], d["command"], d["frame"]
        positional = frame in GLOBAL_FRAMES and cmd < 100 and not (d["x"] == 0 and d["y"] == 0)
        if positional and not _is_home_item(d):
            alt = d["z"] + (area.home.alt_m if frame in AGL_FRAMES else 0.0)
            e, n, _ = item_enu(d["x"], d["y"], alt, area.home)
            if not area.contains(e, n):
                rep.failures.append(CheckFailure(
                    "geofence", f"waypoint at E {e:.1f} m, N {n:.1f} m is outside the survey area "
                    f"E [{area.east_min:g}, {area.east_max:g}] N [{area.north_min:g}, {area.north_max:g}] m "
                    f"+ {area.margin_m:g} m margin", s))
        if frame in AGL_FRAMES and cmd in AGL_COMMANDS and not (limits.agl_min_m <= d["z"] <= limits.agl_max_m):
            rep.failures.append(CheckFailure(
                "agl", f"height {d['z']:.2f} m above {'terrain' if frame in (10, 11) else 'home'} outside "
                f"[{limits.agl_min_m:g}, {limits.agl_max_m:g}] m", s))
        if cmd == MAV.MAV_CMD_DO_CHANGE_SPEED and d["param2"] >= 0 and not (
                limits.speed_min_ms <= d["param2"] <= limits.speed_max_ms):
            rep.failures.append(CheckFailure(
                "speed", f"DO_CHANGE_SPEED {d['param2']:.2f} m/s outside [{limits.speed_min_ms:g}, "
                f"{limits.speed_max_ms:g}] m/s", s))
    if required_wh is None or available_wh is None:
        rep.failures.append(CheckFailure("battery", "required and available energy not given"))
    else:
        usable = available_wh * (1.0 - limits.battery_reserve)  # the planner's reserve (sim.plan.battery)
        if required_wh > usable:
            rep.failures.append(CheckFailure(
                "battery", f"survey needs {required_wh:.1f} Wh, only {usable:.1f} Wh usable ({available_wh:.1f} Wh "
                f"less the {limits.battery_reserve:.0%} reserve)"))
    fix = getattr(gps_raw, "fix_type", gps_raw)
    if fix is None:
        rep.failures.append(CheckFailure("rtk", "no GPS_RAW_INT received: RTK fix unknown"))
    elif int(fix) != RTK_FIXED:
        name = MAV.enums["GPS_FIX_TYPE"][int(fix)].name if int(fix) in MAV.enums["GPS_FIX_TYPE"] else str(fix)
        rep.failures.append(CheckFailure("rtk", f"GPS fix is {name}, RTK fixed (6) required at the start"))
    for f in rep.failures:
        logger.warning("pre-flight: %s", f)
    return rep


def ensure_safe(items: Sequence[Mapping[str, Any] | Any], area: SurveyArea, limits: Limits = Limits(),
                **kwargs: Any) -> PreflightReport:
    """check_mission, raising PreflightError with every reason if any check fails."""
    rep = check_mission(items, area, limits, **kwargs)
    if not rep.ok:
        raise PreflightError(rep)
    return rep
