"""The twin as a MAVLink 2 vehicle that looks like PX4 SITL on the API side (system 1, component 1).

One UDP socket bound to `bind` (default 127.0.0.1, any port) sends the streams to the configured targets
(127.0.0.1:14540 for the API / MAVSDK, 127.0.0.1:14550 for a GCS) and to every peer it heard a valid message
from; requests are answered on the address they came from. Implemented: HEARTBEAT (PX4 custom modes), the
telemetry streams of hil.twin.telemetry (SET_MESSAGE_INTERVAL and REQUEST_MESSAGE honoured), AUTOPILOT_VERSION,
PARAM protocol (hil.twin.params), TIMESYNC answers, the mission protocol (hil.twin.mission_server) and
COMMAND_LONG / COMMAND_INT with COMMAND_ACK: arm/disarm, NAV_TAKEOFF, NAV_LAND, NAV_RETURN_TO_LAUNCH,
DO_SET_MODE, MISSION_START, DO_REPOSITION, DO_CHANGE_SPEED, DO_SET_MISSION_CURRENT, GET_HOME_POSITION.
Commands and modes are decoded here (MAVLink / PX4 numbers, NED and geodetic -> ENU) and executed by the
frame-free sim.flight.autopilot.Autopilot, whose command log replays the flight offline
(sim.flight.mission_flight); the uploaded mission is flown by sim.flight.guidance through the real-time driver. Undecodable input is counted
(`counters`) and dropped; no datagram can stop the vehicle.
"""

from __future__ import annotations

import logging
import math
import select
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from gprsar.geodesy import GeoPoint, wgs84_to_enu
from hil.mavlink.signing import SigningCounters, configure_signing
from hil.twin.failsafe import DLL_HOLD, DLL_LAND, DLL_RETURN, DataLinkFailsafe
from hil.twin.mission_legs import Item, heading_to_yaw, items_to_legs
from hil.twin.mission_server import MissionServer
from hil.twin.params import ParamTable, default_params
from hil.twin.realtime_driver import RealtimeDriver, TwinState
from hil.twin.telemetry import (DEFAULT_INTERVALS, MAV_LANDED_STATE_IN_AIR, MAV_LANDED_STATE_LANDING,
                                MAV_LANDED_STATE_ON_GROUND, MAV_LANDED_STATE_TAKEOFF, Battery, Telemetry)

logger = logging.getLogger(__name__)

M = mavlink2
# PX4 main / sub modes (px4_custom_mode.h)
MAIN_POSCTL, MAIN_AUTO, MAIN_ALTCTL, MAIN_OFFBOARD = 3, 4, 2, 6
SUB_TAKEOFF, SUB_LOITER, SUB_MISSION, SUB_RTL, SUB_LAND = 2, 3, 4, 5, 6
# the autopilot's modes as PX4 (main, sub) modes
PX4_MODE = {"TAKEOFF": (MAIN_AUTO, SUB_TAKEOFF), "MISSION": (MAIN_AUTO, SUB_MISSION),
            "HOLD": (MAIN_AUTO, SUB_LOITER), "LAND": (MAIN_AUTO, SUB_LAND), "RTL": (MAIN_AUTO, SUB_RTL),
            "POSCTL": (MAIN_POSCTL, 0), "ALTCTL": (MAIN_ALTCTL, 0)}
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
FORCE_MAGIC = 21196
MAX_PEERS = 8
MSG_NAMES = {getattr(M, f"MAVLINK_MSG_ID_{n}"): n for n in list(DEFAULT_INTERVALS) + ["AUTOPILOT_VERSION"]}


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT custom_mode as PX4 encodes it: main mode in bits 16-23, sub mode in bits 24-31."""
    return (main << 16) | (sub << 24)


@dataclass
class Counters:
    """Receive/send counts: datagrams, decoded messages, bad (undecodable) ones, exceptions while handling."""

    datagrams: int = 0
    messages: int = 0
    bad: int = 0
    handler_errors: int = 0
    not_for_us: int = 0
    sent: int = 0
    send_errors: int = 0
    by_type: dict = field(default_factory=dict)


class TwinVehicle:
    """MAVLink endpoint of the twin: socket, peers, streams, commands, mission; run() until stop()."""

    def __init__(self, driver: RealtimeDriver, home: GeoPoint, *, targets: tuple = (("127.0.0.1", 14540),
                 ("127.0.0.1", 14550)), bind: tuple[str, int] = ("127.0.0.1", 0), system_id: int = 1,
                 battery_wh: float, hover_power_w: float, signing_key: bytes | None = None) -> None:
        """driver: the (not yet started) driver; home: the local ENU origin; ports on 127.0.0.1.

        signing_key (32 bytes): MAVLink 2 signing on: everything sent is signed, unsigned or wrongly signed
        messages are rejected (counted in `signing_counters` and as bad datagrams) and never handled.
        """
        self.driver, self.autopilot, self.guidance, self.home = driver, driver.autopilot, driver.guidance, home
        self.lock = driver.lock
        self.targets = [tuple(t) for t in targets]
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)  # bursts (uploads, floods) fit
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self.mav = M.MAVLink(None, srcSystem=system_id, srcComponent=1)
        self.signing_key = signing_key
        self.signing_counters: SigningCounters | None = None
        if signing_key is not None:
            self.signing_counters = configure_signing(self.mav, signing_key, link_id=0)
        self.sysid = system_id
        self.counters = Counters()
        self.peers: dict[tuple, Any] = {}  # address -> parser
        self.heard: list[tuple] = []
        self.intervals = dict(DEFAULT_INTERVALS)
        self._next_due = {n: 0.0 for n in self.intervals}
        g = self.guidance
        self.params = ParamTable(default_params(cruise_speed=g.config.cruise_speed,
                                                takeoff_alt=g.config.takeoff_agl, rtl_alt=g.config.rtl_agl,
                                                acc_rad=g.config.acceptance_radius,
                                                land_speed=g.config.descent_speed,
                                                acc_hor=g.config.accel_max))
        self.mission = MissionServer(self.mav, self._on_mission)
        self.failsafe = DataLinkFailsafe(self.params)
        s = driver.state
        # home: the ground under the vehicle at start (relative altitudes are then heights above that ground)
        x0, y0 = float(s.pos_true[0]), float(s.pos_true[1])
        self.home_enu = np.array([x0, y0, float(driver.core.terrain.height(x0, y0))])
        self.telemetry = Telemetry(self.mav, home, self.home_enu, Battery(battery_wh, hover_power_w))
        self._heartbeat_wall = -math.inf  # wall time [s] of the last heartbeat
        self._triggers: deque[tuple[float, int]] = deque(maxlen=1000)  # radar trigger events to announce
        self._stop = threading.Event()
        self._last_range = math.nan
        self._last_t = s.t

    @property
    def mode(self) -> tuple[int, int]:
        """The PX4 (main, sub) mode of the autopilot."""
        return PX4_MODE[self.autopilot.mode]

    # ----- I/O
    def _send(self, msg: Any, peer: tuple | None = None) -> None:
        """Pack once and send to `peer`, or to every target and heard peer."""
        try:
            buf = msg.pack(self.mav)
        except Exception:  # noqa: BLE001 - a bad value must not stop the vehicle
            self.counters.send_errors += 1
            logger.exception("could not pack %s", msg.get_type())
            return
        dests = [peer] if peer is not None else self.destinations()
        for d in dests:
            try:
                self.sock.sendto(buf, d)
                self.counters.sent += 1
            except OSError:
                self.counters.send_errors += 1

    def destinations(self) -> list[tuple]:
        """Where the streams go: the targets, then the peers heard from."""
        out = list(self.targets)
        for p in self.heard:
            if p not in out:
                out.append(p)
        return out

    def _parser(self, addr: tuple) -> Any:
        p = self.peers.get(addr)
        if p is None:
            if len(self.peers) >= 4 * MAX_PEERS:
                self.peers.clear()
            p = M.MAVLink(None, srcSystem=self.sysid, srcComponent=1)
            p.robust_parsing = True
            if self.signing_key is not None:  # each peer's parser checks signatures into the shared counters
                configure_signing(p, self.signing_key, sign_outgoing=False, counters=self.signing_counters)
            self.peers[addr] = p
        return p

    def receive(self, data: bytes, addr: tuple) -> None:
        """Decode one datagram from addr and handle its messages (never raises)."""
        c = self.counters
        c.datagrams += 1
        try:
            parser = self._parser(addr)
            msgs = parser.parse_buffer(data) or []
            if len(parser.buf) > parser.buf_index:  # a datagram holds whole packets: drop a torn tail
                self.peers.pop(addr, None)
        except Exception:  # noqa: BLE001 - any undecodable datagram is counted and dropped
            c.bad += 1
            self.peers.pop(addr, None)
            return
        for m in msgs:
            # BAD_DATA, and UNKNOWN_<id>: a message id outside the dialect, whose CRC pymavlink cannot check
            # (line noise with a 0xFD in it); PX4's parser drops both, so they never count as "heard"
            if m.get_type() == "BAD_DATA" or m.get_type().startswith("UNKNOWN_"):
                c.bad += 1
                continue
            c.messages += 1
            self.failsafe.heard(self.driver.state.t)
            c.by_type[m.get_type()] = c.by_type.get(m.get_type(), 0) + 1
            if addr not in self.heard and len(self.heard) < MAX_PEERS:
                self.heard.append(addr)
                logger.info("heard from %s:%d (system %d)", addr[0], addr[1], m.get_srcSystem())
            try:
                self.handle(m, addr)
            except Exception:  # noqa: BLE001
                c.handler_errors += 1
                logger.exception("error handling %s", m.get_type())

    # ----- dispatch
    def _for_us(self, m: Any) -> bool:
        ts = getattr(m, "target_system", 0)
        tc = getattr(m, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, 1)

    def handle(self, m: Any, addr: tuple) -> None:
        """Act on one decoded message from addr."""
        t = m.get_type()
        if not self._for_us(m):
            self.counters.not_for_us += 1
            return
        if t in ("COMMAND_LONG", "COMMAND_INT"):
            self._command(m, addr)
        elif t.startswith("MISSION_") and t not in ("MISSION_SET_CURRENT",):
            with self.lock:
                out = self.mission.handle(m, addr)
            for msg, peer in out:
                self._send(msg, peer)
        elif t == "MISSION_SET_CURRENT":
            self._set_current(int(m.seq))
            self._send(self._stream_msg("MISSION_CURRENT"), addr)
        elif t == "PARAM_REQUEST_LIST":
            for k in range(len(self.params)):
                self._send(self._param_value(k), addr)
        elif t == "PARAM_REQUEST_READ":
            k = self.params.find(m.param_id, int(m.param_index))
            if k is not None:
                self._send(self._param_value(k), addr)
        elif t == "PARAM_SET":
            k = self.params.find(m.param_id, -1)
            if k is not None and math.isfinite(m.param_value):
                self.params.set_from_wire(k, float(m.param_value), int(m.param_type))
                self._apply_params()
                self._send(self._param_value(k), addr)
        elif t == "TIMESYNC":
            if m.tc1 == 0:  # answered on the vehicle clock, the one time_boot_ms counts (PX4: boot time)
                self._send(self.mav.timesync_encode(int(round(self.driver.state.t * 1e9)), m.ts1), addr)
        elif t == "SET_MODE":
            self._set_mode(int(m.custom_mode >> 16) & 0xFF, int(m.custom_mode >> 24) & 0xFF)

    def _param_value(self, k: int) -> Any:
        p = self.params.params[k]
        return self.mav.param_value_encode(p.name.encode(), self.params.wire_value(k), p.type, len(self.params), k)

    def _apply_params(self) -> None:
        p = self.params
        with self.lock:
            self.autopilot.configure({"takeoff_agl": p.get("MIS_TAKEOFF_ALT"), "rtl_agl": p.get("RTL_RETURN_ALT"),
                                      "acceptance_radius": p.get("NAV_ACC_RAD"),
                                      "descent_speed": p.get("MPC_LAND_SPEED"),
                                      "accel_max": p.get("MPC_ACC_HOR")})

    # ----- mission / modes
    def _on_mission(self, items: list[Item]) -> None:
        """A new mission was stored (called under the lock)."""
        legs = items_to_legs(items, self.home)
        self.autopilot.set_mission(legs)
        logger.info("mission of %d items -> %d legs", len(items), len(legs))

    def _set_current(self, seq: int) -> bool:
        with self.lock:
            if not self.autopilot.set_current(seq):
                return False
            self.mission.current_seq = self.guidance.current_seq
        return True

    def _status(self, text: str, severity: int = 6) -> None:
        self._send(self.mav.statustext_encode(severity, text.encode()[:50]))
        logger.info("%s", text)

    def _set_mode(self, main: int, sub: int) -> int:
        """Switch to the PX4 mode (main, sub); the MAV_RESULT."""
        if main in (MAIN_POSCTL, MAIN_ALTCTL):
            sub = 0
        name = next((n for n, ms in PX4_MODE.items() if ms == (main, sub)), None)
        if name is None:
            return UNSUPPORTED
        with self.lock:
            return int(self.autopilot.set_mode(name))

    def _arm(self, arm: bool, force: bool) -> int:
        with self.lock:
            was = self.autopilot.armed
            result = self.autopilot.arm(force) if arm else self.autopilot.disarm(force)
            changed = self.autopilot.armed != was
        if changed:
            self._status("Armed by external command" if arm else "Disarmed by external command")
        return int(result)

    def _rel_alt(self, alt_amsl: float) -> float:
        """Height above home [m] of an AMSL altitude [m]."""
        return alt_amsl - self.telemetry.home_lla[2]

    def _xy_of(self, lat: float, lon: float) -> tuple[float, float] | None:
        if not (math.isfinite(lat) and math.isfinite(lon)) or (lat == 0 and lon == 0):
            return None
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            return None
        e = wgs84_to_enu(np.array([lat, lon, self.home.alt_m]), self.home)
        return float(e[0]), float(e[1])

    def _command(self, m: Any, addr: tuple) -> None:
        cmd = int(m.command)
        p = [float(getattr(m, f"param{k}")) for k in range(1, 5)]
        if m.get_type() == "COMMAND_INT":
            lat, lon, alt = m.x * 1e-7, m.y * 1e-7, float(m.z)
            if m.frame in (3, 6, 10, 11):  # relative / terrain: make it AMSL for the common path
                alt = alt + self.telemetry.home_lla[2] if math.isfinite(alt) else alt
        else:
            lat, lon, alt = float(m.param5), float(m.param6), float(m.param7)
        result = self._run_command(cmd, p, lat, lon, alt, addr)
        if result is not None:
            self._send(self.mav.command_ack_encode(cmd, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()),
                       addr)

    def _run_command(self, cmd: int, p: list[float], lat: float, lon: float, alt: float,
                     addr: tuple) -> int | None:
        """Execute one command; the MAV_RESULT (None: already answered)."""
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm(p[0] > 0.5, int(round(p[1])) == FORCE_MAGIC if math.isfinite(p[1]) else False)
        if cmd == M.MAV_CMD_DO_SET_MODE:
            if not math.isfinite(p[1]):
                return DENIED
            return self._set_mode(int(p[1]), int(p[2]) if math.isfinite(p[2]) else 0)
        ap = self.autopilot
        if cmd == M.MAV_CMD_NAV_TAKEOFF:
            with self.lock:
                return int(ap.takeoff(self._rel_alt(alt) if math.isfinite(alt) else math.nan))
        if cmd == M.MAV_CMD_NAV_LAND:
            x, y = self._xy_of(lat, lon) or (math.nan, math.nan)
            with self.lock:
                return int(ap.land(x, y))
        if cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            with self.lock:
                return int(ap.rtl())
        if cmd == M.MAV_CMD_MISSION_START:
            with self.lock:
                return int(ap.start_mission(int(p[0]) if math.isfinite(p[0]) and p[0] >= 0 else -1))
        if cmd == M.MAV_CMD_DO_REPOSITION:
            xy = self._xy_of(lat, lon)
            with self.lock:
                x, y = xy if xy else self.guidance.target[0:2]
                return int(ap.goto(x, y, self._rel_alt(alt) if math.isfinite(alt) else math.nan,
                                   heading_to_yaw(p[3]), p[0]))
        if cmd == M.MAV_CMD_DO_CHANGE_SPEED:
            with self.lock:
                return int(ap.set_speed(p[1]))
        if cmd == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            return ACCEPTED if math.isfinite(p[0]) and self._set_current(int(p[0])) else DENIED
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(int(p[0]) if math.isfinite(p[0]) else -1, p[1])
        if cmd == M.MAV_CMD_REQUEST_MESSAGE:
            name = MSG_NAMES.get(int(p[0]) if math.isfinite(p[0]) else -1)
            if name is None:
                return UNSUPPORTED
            self._send(self.mav.command_ack_encode(cmd, ACCEPTED), addr)
            self._send(self._stream_msg(name), addr)
            return None
        if cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send(self.mav.command_ack_encode(cmd, ACCEPTED), addr)
            self._send(self._stream_msg("AUTOPILOT_VERSION"), addr)
            return None
        if cmd == M.MAV_CMD_GET_HOME_POSITION:
            self._send(self.mav.command_ack_encode(cmd, ACCEPTED), addr)
            self._send(self._stream_msg("HOME_POSITION"), addr)
            return None
        return UNSUPPORTED

    def _set_interval(self, msg_id: int, interval_us: float) -> int:
        name = MSG_NAMES.get(msg_id)
        if name is None or name == "AUTOPILOT_VERSION" or not math.isfinite(interval_us):
            return UNSUPPORTED if name is None else DENIED
        if interval_us == 0:
            self.intervals[name] = DEFAULT_INTERVALS[name]
        elif interval_us < 0:
            self.intervals[name] = 0.0
        else:
            self.intervals[name] = max(interval_us * 1e-6, 0.002)
        self._next_due[name] = 0.0
        return ACCEPTED

    # ----- streams
    def _landed_state(self) -> int:
        g = self.guidance
        if not self.driver.armed or g.mode == "IDLE":
            return MAV_LANDED_STATE_ON_GROUND
        if g.mode == "LAND":
            if g.landed:
                return MAV_LANDED_STATE_ON_GROUND
            return MAV_LANDED_STATE_IN_AIR if g.land_phase == "approach" else MAV_LANDED_STATE_LANDING
        if g.mode == "TAKEOFF" or (g.mode == "MISSION" and g.mission and g.current < len(g.mission)
                                   and g.mission[g.current].kind == "takeoff"):
            return MAV_LANDED_STATE_TAKEOFF
        return MAV_LANDED_STATE_IN_AIR

    def _stream_msg(self, name: str, state: TwinState | None = None) -> Any:
        with self.lock:
            s = self.driver.state if state is None else state
            base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_AUTO_ENABLED | \
                M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
            if self.driver.armed:
                base |= M.MAV_MODE_FLAG_SAFETY_ARMED
            if not math.isfinite(s.range_m):
                s = _with_range(s, self._last_range)
            kw = dict(base_mode=base, custom_mode=px4_custom_mode(*self.mode), landed_state=self._landed_state(),
                      mission_seq=self.guidance.current_seq, mission_total=len(self.mission.missions[0]))
        return self.telemetry.build(name, s, **kw)

    def _tick(self) -> None:
        """Vehicle logic between packets: reached items, the autopilot's events, battery, failsafe, streams."""
        g, d = self.guidance, self.driver
        with self.lock:
            s = d.state
            if math.isfinite(s.range_m):
                self._last_range = s.range_m
            if d.armed:
                hover = d.core.airframe.hover_thrust / d.core.airframe.thrust_max
                self.telemetry.battery.drain(max(s.t - self._last_t, 0.0), s.thrust_frac / hover)
            self._last_t = s.t
            reached = g.pop_reached()
            events = self.autopilot.pop_events()
            self.mission.current_seq = max(g.current_seq, 0)
        for seq in reached:
            self._send(self.mav.mission_item_reached_encode(seq))
        if reached:
            self._send(self._stream_msg("MISSION_CURRENT"))
        for text in events:
            self._status(text)
        self._failsafe_tick()
        for msg, peer in self.mission.tick():
            self._send(msg, peer)
        while self._triggers:
            t_trig, seq = self._triggers.popleft()
            self._send(self.mav.camera_trigger_encode(max(int(round(t_trig * 1e6)), 0), seq & 0xFFFFFFFF))
        self._streams(s)

    def camera_trigger(self, t_vehicle: float, seq: int) -> None:
        """A trigger on the capture input (the radar's trigger line) at vehicle time t_vehicle [s]: sent as
        CAMERA_TRIGGER (time_usec, seq) from the vehicle loop, as PX4's camera capture reports it (thread safe)."""
        self._triggers.append((float(t_vehicle), int(seq)))

    def _streams(self, now: TwinState) -> None:
        """Send the streams that are due on the simulation clock at snapshot `now` (rates scale with SPEEDUP, as
        PX4 SITL's in lockstep), every message of a tick from that one snapshot, so that time_boot_ms never goes
        back across the streams; the heartbeat also goes out at least once a wall second so that a peer's link
        timeout never fires while the simulation runs slower than real time or stalls."""
        t_sim = now.t
        now_wall = time.monotonic()
        for name, iv in self.intervals.items():
            if iv <= 0:
                continue
            due = self._next_due[name]
            wall_due = name == "HEARTBEAT" and now_wall - self._heartbeat_wall >= 1.0
            if t_sim >= due or wall_due:
                self._next_due[name] = t_sim + iv if due == 0.0 or t_sim - due > iv else due + iv
                if name == "HEARTBEAT":
                    self._heartbeat_wall = now_wall
                self._send(self._stream_msg(name, now))

    def _failsafe_tick(self) -> None:
        """Data-link-loss failsafe (hil.twin.failsafe): switch to the NAV_DLL_ACT mode and announce it."""
        g = self.guidance
        with self.lock:
            flying = self.driver.armed and g.mode != "IDLE" and not g.landed
            ev = self.failsafe.update(self.driver.state.t, flying, g.mode == "LAND")
        if ev is None:
            return
        if ev.action is not None:
            with self.lock:
                self.autopilot.set_mode({DLL_HOLD: "HOLD", DLL_RETURN: "RTL", DLL_LAND: "LAND"}[ev.action])
        self._status(ev.text, M.MAV_SEVERITY_CRITICAL if ev.action is not None else M.MAV_SEVERITY_INFO)

    # ----- run
    def run(self, duration: float | None = None) -> None:
        """Start the driver and serve until stop() (or duration [s wall]); stops the driver on the way out."""
        if self.driver._thread is None:
            self.driver.start()
        t_end = None if duration is None else time.monotonic() + duration
        try:
            while not self._stop.is_set() and (t_end is None or time.monotonic() < t_end):
                if self.driver.error is not None:
                    raise RuntimeError("the flight core stopped") from self.driver.error
                r, _, _ = select.select([self.sock], [], [], 0.005)
                if r:
                    for _ in range(256):
                        try:
                            data, addr = self.sock.recvfrom(65535)
                        except (BlockingIOError, InterruptedError):
                            break
                        except OSError:
                            self.counters.bad += 1
                            break
                        self.receive(data, addr)
                self._tick()
        finally:
            self.driver.stop()

    def start(self) -> threading.Thread:
        """run() in a daemon thread (for tests)."""
        th = threading.Thread(target=self.run, name="twin-vehicle", daemon=True)
        th.start()
        self._thread = th
        return th

    def stop(self) -> None:
        """Ask run() to return."""
        self._stop.set()

    def close(self) -> None:
        """Stop, wait for the thread and close the socket."""
        self.stop()
        th = getattr(self, "_thread", None)
        if th is not None:
            th.join(5.0)
        self.sock.close()


def _with_range(s: Any, r: float) -> Any:
    """A copy of snapshot s with range_m = r (the last valid reading)."""
    from dataclasses import replace

    return replace(s, range_m=r)
