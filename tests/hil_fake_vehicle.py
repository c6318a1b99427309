"""A minimal pymavlink vehicle on 127.0.0.1 for the bench-side MAVLink tests, with injectable faults.

It sends (udpout to the GCS port) HEARTBEAT from component 1, SYSTEM_TIME, GPS_RAW_INT, GLOBAL_POSITION_INT,
ATTITUDE, LOCAL_POSITION_NED at `rate_hz`, answers TIMESYNC and serves the mission protocol. Faults:
drop_items (ignore the first arrival of those item seqs), duplicate_requests, legacy_requests (MISSION_REQUEST
non-INT), mission_mute, ack_error, corrupt_readback, go_silent(duration), restart(), clock_jump(s), fix_type.
gps_first sends GPS_RAW_INT (no time_boot_ms) ahead of SYSTEM_TIME in each burst.
"""

from __future__ import annotations

import threading
import time

from hil.mavlink.connection import MAV, open_connection
from hil.mavlink.signing import configure_signing
from udp_ports import free_udp_port


class FakeVehicle:
    """A thread that plays an autopilot (sysid 1, compid 1) talking to udpin:127.0.0.1:`gcs_port`."""

    def __init__(self, gcs_port: int, *, sysid: int = 1, rate_hz: float = 20.0, key: bytes | None = None,
                 clock_offset_s: float = 0.0, clock_rate: float = 1.0, gps_first: bool = False):
        self.gcs_port, self.sysid, self.rate_hz, self.key = gcs_port, sysid, rate_hz, key
        self.gps_first = gps_first
        self.clock_offset_s, self.clock_rate = clock_offset_s, clock_rate
        self.fix_type = 6
        self.lat, self.lon, self.alt_mm, self.rel_alt_mm = 473977418, 85455939, 500000, 10000
        self.drop_items: set[int] = set()
        self.duplicate_requests = False
        self.legacy_requests = False
        self.mission_mute = False
        self.ack_error: int | None = None
        self.corrupt_readback: dict[int, dict] = {}
        self.request_timeout = 0.3
        self.mission: list = []
        self.current = 0
        self.received: list = []  # every decoded message from the GCS side
        self.signing_counters = None
        self._silent_until = 0.0
        self._boot0 = time.monotonic()
        self._jump_s = 0.0
        self._dropped: set[int] = set()
        self._upload: dict | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._conn = self._open()
        self._thread = threading.Thread(target=self._run, name="fake-vehicle", daemon=True)

    def _open(self):
        conn = open_connection(f"udpout:127.0.0.1:{self.gcs_port}", source_system=self.sysid, source_component=1)
        if self.key is not None:
            self.signing_counters = configure_signing(conn, self.key, link_id=1)
        return conn

    # ---- control ----
    def start(self) -> "FakeVehicle":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self._conn.close()

    def go_silent(self, duration: float) -> None:
        """Send nothing and answer nothing for `duration` s."""
        self._silent_until = time.monotonic() + duration

    def restart(self) -> None:
        """A reboot: new socket (new source port), boot clock from 0, mission state kept (it is in flash)."""
        with self._lock:
            self._conn.close()
            self._boot0 = time.monotonic()
            self._jump_s = 0.0
            self._upload = None
            self._conn = self._open()

    def clock_jump(self, seconds: float) -> None:
        """Make the boot clock jump by `seconds` (forward > 0)."""
        self._jump_s += seconds

    def boot_s(self) -> float:
        return (time.monotonic() - self._boot0) * self.clock_rate + self._jump_s

    def send(self, msg) -> None:
        self._conn.mav.send(msg)

    # ---- loop ----
    def _run(self) -> None:
        period, next_tx, next_hb = 1.0 / self.rate_hz, 0.0, 0.0
        while not self._stop.is_set():
            with self._lock:
                now = time.monotonic()
                silent = now < self._silent_until
                try:
                    while True:
                        m = self._conn.recv_msg()
                        if m is None:
                            break
                        if not silent and m.get_type() != "BAD_DATA":
                            self.received.append(m)
                            self._answer(m)
                    if not silent:
                        if now >= next_hb:
                            self.send(MAV.MAVLink_heartbeat_message(MAV.MAV_TYPE_QUADROTOR,
                                                                    MAV.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4, 3))
                            next_hb = now + 0.2
                        if now >= next_tx:
                            self._telemetry()
                            next_tx = now + period
                        self._mission_tick(now)
                except OSError:
                    pass
            self._stop.wait(0.005)

    def _telemetry(self) -> None:
        b = self.boot_s()
        ms, us = int(b * 1000) & 0xFFFFFFFF, int(b * 1e6)
        gps = MAV.MAVLink_gps_raw_int_message(us, self.fix_type, self.lat, self.lon, self.alt_mm, 80, 120, 500, 0, 14)
        if self.gps_first:
            self.send(gps)
        self.send(MAV.MAVLink_system_time_message(int(time.time() * 1e6), ms))
        if not self.gps_first:
            self.send(gps)
        self.send(MAV.MAVLink_global_position_int_message(ms, self.lat, self.lon, self.alt_mm, self.rel_alt_mm,
                                                          100, 200, -30, 9000))
        self.send(MAV.MAVLink_attitude_message(ms, 0.01, 0.02, 1.5, 0.0, 0.0, 0.0))
        self.send(MAV.MAVLink_local_position_ned_message(ms, 1.0, 2.0, -10.0, 0.1, 0.2, -0.3))
        self.send(MAV.MAVLink_distance_sensor_message(ms, 20, 4000, 1000, 0, 0, MAV.MAV_SENSOR_ROTATION_PITCH_270, 0))

    # ---- protocol ----
    def _answer(self, m) -> None:
        t = m.get_type()
        if t == "TIMESYNC" and m.tc1 == 0:
            vehicle_ns = int((self.boot_s() + self.clock_offset_s) * 1e9)
            self.send(MAV.MAVLink_timesync_message(vehicle_ns, m.ts1))
            return
        if self.mission_mute or t not in ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_REQUEST_LIST",
                                          "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_CLEAR_ALL",
                                          "MISSION_SET_CURRENT", "MISSION_ACK"):
            return
        src = (m.get_srcSystem(), m.get_srcComponent())
        if t == "MISSION_COUNT":
            self._upload = {"n": m.count, "items": {}, "next": 0, "src": src, "t": 0.0}
            if m.count == 0:
                self.mission = []
                self._ack(src, MAV.MAV_MISSION_ACCEPTED)
                self._upload = None
            else:
                self._request(0)
        elif t == "MISSION_ITEM_INT" and self._upload is not None:
            s = m.seq
            if s in self.drop_items and s not in self._dropped:
                self._dropped.add(s)
                return
            if s != self._upload["next"]:
                return
            self._upload["items"][s] = m
            self._upload["next"] = s + 1
            if s + 1 == self._upload["n"]:
                if self.ack_error is not None:
                    self._ack(src, self.ack_error)
                else:
                    self.mission = [self._upload["items"][k] for k in range(self._upload["n"])]
                    self._ack(src, MAV.MAV_MISSION_ACCEPTED)
                self._upload = None
            else:
                self._request(s + 1)
        elif t == "MISSION_REQUEST_LIST":
            self.send(MAV.MAVLink_mission_count_message(src[0], src[1], len(self.mission), 0))
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and 0 <= m.seq < len(self.mission):
            it = self.mission[m.seq]
            f = {k: getattr(it, k) for k in ("frame", "command", "current", "autocontinue", "param1", "param2",
                                              "param3", "param4", "x", "y", "z")}
            f.update(self.corrupt_readback.get(m.seq, {}))
            self.send(MAV.MAVLink_mission_item_int_message(src[0], src[1], m.seq, f["frame"], f["command"],
                                                           f["current"], f["autocontinue"], f["param1"],
                                                           f["param2"], f["param3"], f["param4"], f["x"], f["y"],
                                                           f["z"], 0))
        elif t == "MISSION_CLEAR_ALL":
            self.mission = []
            self._ack(src, MAV.MAV_MISSION_ACCEPTED)
        elif t == "MISSION_SET_CURRENT" and 0 <= m.seq < len(self.mission):
            self.current = m.seq
            self.send(MAV.MAVLink_mission_current_message(m.seq))

    def _ack(self, src, result: int) -> None:
        self.send(MAV.MAVLink_mission_ack_message(src[0], src[1], result, 0))

    def _request(self, seq: int) -> None:
        src = self._upload["src"]
        cls = MAV.MAVLink_mission_request_message if self.legacy_requests else MAV.MAVLink_mission_request_int_message
        for _ in range(2 if self.duplicate_requests else 1):
            self.send(cls(src[0], src[1], seq, 0))
        self._upload["t"] = time.monotonic()

    def _mission_tick(self, now: float) -> None:
        u = self._upload
        if u is not None and now - u["t"] > self.request_timeout:
            self._request(u["next"])  # the vehicle re-requests what it still needs


class Bench:
    """A VehicleLink on udpin:127.0.0.1:<free port> and a FakeVehicle talking to it (context manager)."""

    def __init__(self, link_kw: dict | None = None, vehicle_kw: dict | None = None):
        from hil.mavlink.link import VehicleLink
        self.port = free_udp_port()
        self.link = VehicleLink(f"udpin:127.0.0.1:{self.port}", **({"loss_timeout": 0.5} | (link_kw or {})))
        self.vehicle = FakeVehicle(self.port, **(vehicle_kw or {}))

    def __enter__(self) -> "Bench":
        self.link.start()
        self.vehicle.start()
        assert self.link.wait_connected(3.0), "no vehicle heartbeat within 3 s"
        return self

    def __exit__(self, *exc) -> None:
        self.vehicle.stop()
        self.link.close()


def waypoints(n: int, lat0: int = 473977418, lon0: int = 85455939) -> list[dict]:
    """n NAV_WAYPOINT items (relative alt 10 m) 0.1 m apart going north, as MISSION_ITEM_INT field dicts."""
    return [dict(seq=i, frame=3, command=16, current=0, autocontinue=1, param1=0.0, param2=0.2, param3=0.0,
                 param4=float("nan"), x=lat0 + i * 9, y=lon0, z=10.0) for i in range(n)]
