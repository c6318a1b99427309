"""Telemetry capture on a VehicleLink: every message with bench and vehicle clocks, time series, gaps, .tlog.

Each record holds the bench clock (time.monotonic [s] and Unix time [s]) and the vehicle clock (time_boot_ms
or time_usec [s] where the message has one). Series for geo-referencing: "position_global" (lat, lon [deg],
alt, relative_alt [m]; plus east, north, up [m] when a home is given), "position_enu" (LOCAL_POSITION_NED as
ENU x, y, z [m] and vx, vy, vz [m/s] via hil.frames), "attitude" (roll, pitch, yaw [rad], FRD/NED as sent),
"gps" (fix_type, satellites), "distance" (DISTANCE_SENSOR current_distance [m]). Only received samples are
stored; link-loss gaps come from the link and RTK-fix losses are recorded as intervals. Every record and sample
carries the vehicle boot it came from (`link.boots` when received): vehicle times restart at a reboot, so they
are comparable only within one boot; the TIMESYNC estimate restarts at a reboot too. After a link-loss gap, what
arrives before the autopilot's first time_boot_ms (HEARTBEAT, GPS_RAW_INT, ...) is tagged with the boot that
reading tells (the link decides a reboot on it).
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from gprsar.geodesy import GeoPoint
from hil.frames import ned_to_enu
from hil.mavlink.boot import boot_time_s
from hil.mavlink.connection import MAV
from hil.mavlink.geo import item_enu
from hil.mavlink.link import LinkEvent, LinkGap, VehicleLink
from hil.mavlink.timesync import ClockSync
from hil.mavlink.tlog import TlogWriter

logger = logging.getLogger(__name__)
RTK_FIXED = MAV.GPS_FIX_TYPE_RTK_FIXED
MAX_UNSURE = 100_000  # entries tagged provisionally after a gap; beyond that (no time_boot_ms at all) keep them


@dataclass(frozen=True)
class Record:
    """One received message with bench monotonic/wall times [s] and its vehicle time [s] (None if it has none)."""

    t_bench: float
    t_wall: float
    t_vehicle: float | None
    msg_type: str
    msg: Any
    boot: int = 0  # the vehicle boot (link.boots) it came from


@dataclass
class RtkLoss:
    """An interval [s, bench monotonic] without RTK fixed; end None while it lasts."""

    start: float
    fix_type: int
    end: float | None = None


@dataclass
class Series:
    """A time series: bench times [s], vehicle times [s] (NaN if none), vehicle boots and named value columns."""

    columns: tuple[str, ...]
    t_bench: list[float] = field(default_factory=list)
    t_vehicle: list[float] = field(default_factory=list)
    rows: list[tuple[float, ...]] = field(default_factory=list)
    boot: list[int] = field(default_factory=list)

    def array(self) -> np.ndarray:
        """Values [n, len(columns)]."""
        return np.array(self.rows, dtype=np.float64).reshape(len(self.rows), len(self.columns))

    def column(self, name: str) -> np.ndarray:
        """One column's values."""
        return self.array()[:, self.columns.index(name)]


def vehicle_time(msg: Any) -> float | None:
    """Vehicle time [s] of a message: time_usec or time_boot_ms (None if it has neither)."""
    us = getattr(msg, "time_usec", None)
    if us is not None and msg.get_type() != "SYSTEM_TIME":  # SYSTEM_TIME.time_usec is the Unix time
        return us * 1e-6
    ms = getattr(msg, "time_boot_ms", None)
    return None if ms is None else ms * 1e-3


class TelemetryCapture:
    """Record everything a VehicleLink receives; optional .tlog and TIMESYNC clock estimation."""

    def __init__(self, link: VehicleLink, *, home: GeoPoint | None = None, tlog_path: str | None = None,
                 keep_records: bool = True, max_records: int = 1_000_000, clock: ClockSync | None = None):
        """Attach to `link` (callbacks registered now)."""
        self.link, self.home = link, home
        self.keep_records, self.max_records = keep_records, max_records
        self.records: list[Record] = []
        self.clock = clock or ClockSync()
        self.tlog = TlogWriter(tlog_path) if tlog_path else None
        self.rtk_losses: list[RtkLoss] = []
        self.series: dict[str, Series] = {
            "position_global": Series(("lat", "lon", "alt", "relative_alt", "east", "north", "up")),
            "position_enu": Series(("x", "y", "z", "vx", "vy", "vz")),
            "attitude": Series(("roll", "pitch", "yaw")),
            "gps": Series(("fix_type", "satellites")),
            "distance": Series(("distance",)),
        }
        self._lock = threading.Lock()
        self._fix: int | None = None
        self._unsure = False  # a gap closed and no boot-time reading since: the boot of what arrives is open
        self._unsure_records: list[int] = []
        self._unsure_samples: list[tuple[str, int]] = []
        link.add_callback("*", self._on_msg)
        link.on_event(self._on_event)

    def close(self) -> None:
        """Detach from the link and close the .tlog."""
        self.link.remove_callback("*", self._on_msg)
        self.link.remove_event_callback(self._on_event)
        if self.tlog is not None:
            self.tlog.close()

    # ---- TIMESYNC ----
    def send_timesync(self) -> bool:
        """Send one TIMESYNC request (tc1=0, ts1=bench ns) to the vehicle."""
        return self.link.send(MAV.MAVLink_timesync_message(0, ClockSync.now_ns()))

    def sync_clock(self, n: int = 10, period: float = 0.05, timeout: float = 1.0) -> int:
        """Do up to n TIMESYNC exchanges `period` s apart (each waiting <= timeout s); returns the replies used."""
        got = 0
        for _ in range(n):
            exp = self.link.expect("TIMESYNC", lambda m: m.tc1 != 0)
            self.send_timesync()
            if exp.wait(timeout) is not None:
                got += 1
            time.sleep(period)
        return got

    # ---- recording ----
    def _on_event(self, ev: LinkEvent) -> None:
        if ev.kind == "reboot":  # the vehicle's clock restarted: offsets from the old boot do not apply
            self.clock.restart(ev.t)
        elif ev.kind == "restored":
            with self._lock:
                self._unsure = True

    def _settle_boot_locked(self, boot: int) -> None:
        """The first boot-time reading after a gap: what came before it since the gap is from `boot`."""
        for i in self._unsure_records:
            if self.records[i].boot != boot:
                self.records[i] = replace(self.records[i], boot=boot)
        for name, i in self._unsure_samples:
            self.series[name].boot[i] = boot
        self._unsure, self._unsure_records, self._unsure_samples = False, [], []

    def _on_msg(self, msg: Any) -> None:
        t = getattr(msg, "_mono", time.monotonic())
        tw = getattr(msg, "_timestamp", time.time())
        mtype = msg.get_type()
        if self.tlog is not None:
            self.tlog.write(msg, tw)
        from_vehicle = msg.get_srcSystem() == self.link.target_system
        if mtype == "TIMESYNC" and msg.tc1 != 0 and from_vehicle:
            self.clock.on_reply(msg.tc1, msg.ts1, int(t * 1e9))
        tv = vehicle_time(msg)
        boot = self.link.boots
        tells_boot = (from_vehicle and msg.get_srcComponent() == self.link.target_component
                      and boot_time_s(msg) is not None)
        with self._lock:
            if self._unsure and (tells_boot or len(self._unsure_records) + len(self._unsure_samples) > MAX_UNSURE):
                self._settle_boot_locked(boot)
            if self.keep_records and len(self.records) < self.max_records:
                self.records.append(Record(t, tw, tv, mtype, msg, boot))
                if self._unsure:
                    self._unsure_records.append(len(self.records) - 1)
            if from_vehicle:
                self._series(t, tv, mtype, msg, boot)

    def _add(self, name: str, t: float, tv: float | None, row: tuple[float, ...], boot: int) -> None:
        s = self.series[name]
        s.t_bench.append(t)
        s.t_vehicle.append(float("nan") if tv is None else tv)
        s.rows.append(row)
        s.boot.append(boot)
        if self._unsure:
            self._unsure_samples.append((name, len(s.boot) - 1))

    def _series(self, t: float, tv: float | None, mtype: str, m: Any, boot: int) -> None:
        if mtype == "GLOBAL_POSITION_INT":
            alt = m.alt * 1e-3
            enu = item_enu(m.lat, m.lon, alt, self.home) if self.home else (np.nan, np.nan, np.nan)
            self._add("position_global", t, tv, (m.lat * 1e-7, m.lon * 1e-7, alt, m.relative_alt * 1e-3, *enu), boot)
        elif mtype == "LOCAL_POSITION_NED":
            p = ned_to_enu(np.array([m.x, m.y, m.z]))
            v = ned_to_enu(np.array([m.vx, m.vy, m.vz]))
            self._add("position_enu", t, tv, (*map(float, p), *map(float, v)), boot)
        elif mtype == "ATTITUDE":
            self._add("attitude", t, tv, (m.roll, m.pitch, m.yaw), boot)
        elif mtype == "DISTANCE_SENSOR":
            self._add("distance", t, tv, (m.current_distance * 1e-2,), boot)
        elif mtype == "GPS_RAW_INT":
            self._add("gps", t, tv, (float(m.fix_type), float(m.satellites_visible)), boot)
            fix = int(m.fix_type)
            if fix != RTK_FIXED and (self._fix is None or self._fix == RTK_FIXED):
                self.rtk_losses.append(RtkLoss(t, fix))
                if self._fix is not None:
                    logger.warning("RTK fix lost (fix_type %d)", fix)
            elif fix == RTK_FIXED and self.rtk_losses and self.rtk_losses[-1].end is None:
                self.rtk_losses[-1].end = t
            self._fix = fix

    # ---- queries ----
    @property
    def latest_fix_type(self) -> int | None:
        """fix_type of the latest GPS_RAW_INT (None before the first)."""
        return self._fix

    @property
    def gaps(self) -> list[LinkGap]:
        """Link-loss gaps (from the link)."""
        return list(self.link.gaps)

    def in_gap(self, t_bench: float) -> bool:
        """True if bench time t_bench [s] lies inside a link-loss gap."""
        return any(g.contains(t_bench) for g in self.link.gaps)

    def rtk_fixed_at(self, t_bench: float) -> bool:
        """True if RTK was fixed at bench time t_bench [s] (by the GPS_RAW_INT received)."""
        s = self.series["gps"]
        idx = np.searchsorted(np.asarray(s.t_bench), t_bench, side="right") - 1
        return idx >= 0 and int(s.rows[idx][0]) == RTK_FIXED
