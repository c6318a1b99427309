"""The twin against MAVSDK 4.x (native binding, cmavsdk in-process: there is no mavsdk_server to start):
connect, upload a small survey mission with mission_raw, read it back, arm, start it, and see position,
attitude, GPS fix type and distance-sensor telemetry while it flies."""

from __future__ import annotations

import asyncio
import math
import time

import numpy as np
import pytest

from gprsar.geodesy import enu_to_wgs84
from tests.twin_helpers import HOME, make_twin
from tests.udp_ports import free_udp_port

mavsdk = pytest.importorskip("mavsdk", reason="mavsdk (MAVSDK 4.x native binding) is not installed")
try:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
except Exception as e:  # noqa: BLE001 - the native library may not load on this machine
    pytest.skip(f"MAVSDK native library cannot load here: {e}", allow_module_level=True)


def _items():
    """Takeoff to 1.5 m, speed 1 m/s, two waypoints 1.5 m apart, land (frame 3: relative to home)."""
    pts = [(1.5, 0.0), (1.5, 1.5)]
    rows = [(22, 3, (0, 0, 0, math.nan), int(HOME.lat_deg * 1e7), int(HOME.lon_deg * 1e7), 1.5),
            (178, 2, (1, 1.0, -1, 0), 0, 0, 0.0)]
    for e, n in pts:
        lat, lon, _ = enu_to_wgs84(np.array([e, n, 0.0]), HOME)
        rows.append((16, 3, (0, 0.25, 0, math.nan), int(round(lat * 1e7)), int(round(lon * 1e7)), 1.5))
    rows.append((21, 3, (0, 0, 0, math.nan), 0, 0, 0.0))
    return [MissionItem(seq=k, frame=f, command=c, current=1 if k == 0 else 0, autocontinue=1, param1=p[0],
                        param2=p[1], param3=p[2], param4=p[3], x=x, y=y, z=z, mission_type=0)
            for k, (c, f, p, x, y, z) in enumerate(rows)]


async def _scenario(port: int, v) -> dict:
    out: dict = {}
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await sdk.first_autopilot(timeout_s=60.0)  # a cold numba cache compiles the core first
        assert system is not None, "MAVSDK found no autopilot"
        mission, action, tel = MissionRawAsync(system), ActionAsync(system), TelemetryAsync(system)
        items = _items()
        t0 = time.perf_counter()
        await mission.upload_mission(items)
        out["upload_s"] = time.perf_counter() - t0
        back = await mission.download_mission()
        out["back"] = [(i.command, i.frame, i.x, i.y, round(i.z, 3)) for i in back]
        out["sent"] = [(i.command, i.frame, i.x, i.y, round(i.z, 3)) for i in items]
        await asyncio.sleep(1.0)
        await action.arm()
        await mission.start_mission()
        t_end = time.monotonic() + 60
        seen = {"alt": [], "fix": set(), "dist": [], "roll": []}
        while time.monotonic() < t_end:
            await asyncio.sleep(0.3)
            pos = await tel.position()
            seen["alt"].append(pos.relative_altitude_m)
            seen["fix"].add(str((await tel.gps_info()).fix_type))
            seen["dist"].append((await tel.distance_sensor()).current_distance_m)
            seen["roll"].append((await tel.attitude_euler()).roll_deg)
            if await mission.is_mission_finished() and max(seen["alt"]) > 1.2 and not v.driver.armed:
                break
        out.update(seen)
        out["finished"] = await mission.is_mission_finished()
    return out


pytestmark = pytest.mark.timeout(240)


def test_mavsdk_mission_flight():
    port = free_udp_port()
    v = make_twin(port, speedup=6.0)
    v.start()
    try:
        res = asyncio.run(asyncio.wait_for(_scenario(port, v), 150))
    finally:
        v.close()
    assert res["back"] == res["sent"]
    assert max(res["alt"]) > 1.3, res["alt"]
    # FixType 6 = RTK fixed (MAVSDK prints the enum's value), 5 float, 3 3D
    assert res["fix"] & {"6", "5", "3", "FixType.RTK_FIXED", "FixType.RTK_FLOAT", "FixType.FIX_3D"}, res["fix"]
    assert max(d for d in res["dist"] if math.isfinite(d)) > 1.2
    assert any(math.isfinite(r) for r in res["roll"])
    assert res["finished"]
    print(f"MAVSDK mission upload of {len(res['sent'])} items: {res['upload_s'] * 1000:.0f} ms")
