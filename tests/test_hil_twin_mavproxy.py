"""MAVProxy 1.8 (a separate ground station from PyPI) against the twin, driven from its command line: `wp load`
of a QGC WPL 110 file (checked item by item against what the twin stores), `wp list`, mode AUTO.MISSION, `arm
throttle`, and the flight (take-off to 1.5 m, the waypoints reached, landed and auto-disarmed)."""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from gprsar.geodesy import enu_to_wgs84
from tests.mavproxy_process import MavproxyProcess
from tests.twin_helpers import HOME, make_twin
from tests.udp_ports import free_udp_port

pytest.importorskip("MAVProxy")
pytestmark = pytest.mark.timeout(120)

H = 1.5  # [m] relative altitude of the waypoints (flown as height above ground)
POINTS_ENU = [(2.0, 0.0), (2.0, 2.0), (0.0, 2.0)]
WP_LINE = re.compile(r"(\d+) (\d+) (-?\d+\.\d+) (-?\d+\.\d+) (-?\d+\.\d+) p1=")


def mission_rows() -> list[tuple]:
    """(frame, command, param2, lat, lon, alt) of the QGC WPL mission: home, takeoff, waypoints, land."""
    rows = [(0, 16, 0.0, HOME.lat_deg, HOME.lon_deg, HOME.alt_m),
            (3, 22, 0.0, HOME.lat_deg, HOME.lon_deg, H)]
    for e, n in POINTS_ENU:
        lat, lon, _ = enu_to_wgs84(np.array([e, n, 0.0]), HOME)
        rows.append((3, 16, 0.3, float(lat), float(lon), H))
    rows.append((3, 21, 0.0, 0.0, 0.0, 0.0))
    return rows


def write_qgc_wpl(path: Path, rows: list[tuple]) -> None:
    """The rows as a QGC WPL 110 file (seq current frame command p1-p4 lat lon alt autocontinue)."""
    lines = ["QGC WPL 110"]
    for seq, (frame, cmd, p2, lat, lon, alt) in enumerate(rows):
        lines.append("\t".join(str(v) for v in (seq, int(seq == 0), frame, cmd, 0, p2, 0, 0,
                                                 f"{lat:.8f}", f"{lon:.8f}", f"{alt:.3f}", 1)))
    path.write_text("\n".join(lines) + "\n")


def test_mavproxy_loads_and_flies_a_mission(tmp_path: Path) -> None:
    port = free_udp_port()
    v = make_twin(port, speedup=5.0)  # the twin streams to MAVProxy's udpin port
    rows = mission_rows()
    write_qgc_wpl(tmp_path / "mission.txt", rows)
    v.start()
    mp = MavproxyProcess(port, tmp_path)
    try:
        assert mp.wait_for("online system 1", 30.0), mp.output()[-20:]

        n = mp.send("wp load mission.txt")
        assert mp.wait_for(f"Sent all {len(rows)} waypoints", 10.0, n), mp.output()[n:]
        assert mp.wait_for("Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 5.0, n), mp.output()[n:]
        stored = v.mission.missions[0]
        assert [(it.seq, it.frame, it.command) for it in stored] == [(k, r[0], r[1]) for k, r in enumerate(rows)]
        for it, (_, _, p2, lat, lon, alt) in zip(stored, rows):
            assert abs(it.x - lat * 1e7) <= 1 and abs(it.y - lon * 1e7) <= 1  # MAVProxy truncates to 1e-7 deg
            assert it.z == pytest.approx(alt, abs=1e-3) and it.param2 == pytest.approx(p2, abs=1e-6)

        n = mp.send("wp list")
        assert mp.wait_for(f"Saved {len(rows)} waypoints", 10.0, n), mp.output()[n:]
        listed = [m.groups() for m in (WP_LINE.search(ln) for ln in mp.output()[n:]) if m]
        assert [(int(c), int(f)) for c, f, *_ in listed] == [(r[1], r[0]) for r in rows]
        for (_, _, lat, lon, alt), r in zip(listed, rows):
            assert (float(lat), float(lon), float(alt)) == pytest.approx(r[3:], abs=2e-7)

        # `mode MISSION` fails inside MAVProxy 1.8.75 + pymavlink 2.4.50 for a PX4 autopilot (set_mode gets the
        # px4_map tuple: "required argument is not a float"); DO_SET_MODE base 1, main 4 (AUTO), sub 4 (MISSION)
        n = mp.send("long DO_SET_MODE 1 4 4")
        assert mp.wait_for("DO_SET_MODE: ACCEPTED", 5.0, n), mp.output()[n:]
        assert mp.wait_for("MISSION>", 5.0, n), mp.output()[n:]  # the prompt: the mode from the heartbeat
        assert v.mode == (4, 4)

        n = mp.send("arm throttle")
        assert mp.wait_for("ARMED", 5.0, n), mp.output()[n:]
        h_max, disarmed = 0.0, False
        t_end = time.monotonic() + 45.0
        while time.monotonic() < t_end and not disarmed:
            time.sleep(0.1)
            h_max = max(h_max, float(v.driver.state.h_agl_true))
            disarmed = h_max > 1.0 and not v.driver.armed
        assert disarmed, (v.guidance.mode, v.guidance.current_seq, h_max)
        assert 1.2 < h_max < 2.0
        assert mp.wait_for("DISARMED", 5.0, n), mp.output()[n:]
        wp_seen = {int(m.group(1)) for m in (re.search(r"waypoint (\d+)$", ln) for ln in mp.output()) if m}
        assert {2, 3, 4, 5} <= wp_seen  # MISSION_CURRENT as MAVProxy announced it
    finally:
        mp.close()
        v.close()

    tlogs = sorted(tmp_path.glob("twin/logs/*/flight*/flight.tlog"))
    assert tlogs
    log = mavutil.mavlink_connection(str(tlogs[-1]))
    reached = set()
    while (m := log.recv_match(type="MISSION_ITEM_REACHED")) is not None:
        reached.add(int(m.seq))
    assert {1, 2, 3, 4} <= reached  # takeoff and the three waypoints, as MAVProxy received them
