"""QGroundControl .plan export/import and the ENU <-> WGS84 conversion."""

import copy
import json
import math

import numpy as np
import pytest

from gprsar.geodesy import GeoPoint, enu_to_wgs84, wgs84_to_enu
from gprsar.radar.array_presets import array_preset
from sim.plan.battery import BatterySpec
from sim.plan.qgc_plan import (QGCPlanError, plan_to_qgc, qgc_to_plan, read_qgc_plan, read_qgc_plans, write_qgc_plan,
                               write_qgc_plans)
from sim.plan.sweep_patterns import plan_survey

A3X4 = array_preset("array-3x4")
HOME = GeoPoint(40.65, -3.70, 700.0)
AREA = (0.0, 4.5, 0.0, 12.0)


def _plan(scheme="U-20", **kw):
    return plan_survey(AREA, scheme, A3X4, 1.5, 0.5, **kw)


# ---------------------------------------------------------------- geodesy

def _ecef(lat, lon, h):
    """Slow reference: WGS84 geodetic -> ECEF written out."""
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    la, lo = math.radians(lat), math.radians(lon)
    n = a / math.sqrt(1 - e2 * math.sin(la) ** 2)
    return np.array([(n + h) * math.cos(la) * math.cos(lo), (n + h) * math.cos(la) * math.sin(lo),
                     (n * (1 - e2) + h) * math.sin(la)])


def _enu_ref(lat, lon, h, home):
    la, lo = math.radians(home.lat_deg), math.radians(home.lon_deg)
    r = np.array([[-math.sin(lo), math.cos(lo), 0],
                  [-math.sin(la) * math.cos(lo), -math.sin(la) * math.sin(lo), math.cos(la)],
                  [math.cos(la) * math.cos(lo), math.cos(la) * math.sin(lo), math.sin(la)]])
    return r @ (_ecef(lat, lon, h) - _ecef(home.lat_deg, home.lon_deg, home.alt_m))


def test_geodesy_round_trip_and_reference():
    rng = np.random.default_rng(0)
    enu = rng.uniform(-500, 500, (50, 3))
    lla = enu_to_wgs84(enu, HOME)
    assert np.max(np.abs(wgs84_to_enu(lla, HOME) - enu)) < 1e-6
    for p, q in zip(enu[:10], lla[:10]):
        assert np.allclose(_enu_ref(*q, HOME), p, atol=1e-6)
    # 1 m north is ~1/111 km of latitude
    assert enu_to_wgs84(np.array([0.0, 1.0, 0.0]), HOME)[0] - HOME.lat_deg == pytest.approx(1 / 111_030, rel=2e-3)


def test_geodesy_bad_input():
    with pytest.raises(ValueError, match="latitude"):
        GeoPoint(91.0, 0.0)
    with pytest.raises(ValueError, match="last axis"):
        enu_to_wgs84(np.zeros((3, 2)), HOME)
    with pytest.raises(ValueError, match="latitude"):
        wgs84_to_enu(np.array([[95.0, 0.0, 0.0]]), HOME)


# ---------------------------------------------------------------- export

def test_export_structure():
    plan = _plan()
    doc = plan_to_qgc(plan, HOME, heading="nose-forward")
    json.dumps(doc, allow_nan=False)  # strict JSON: NaN params are written as null
    assert doc["fileType"] == "Plan" and doc["version"] == 1
    assert doc["geoFence"] == {"circles": [], "polygons": [], "version": 2}
    assert doc["rallyPoints"] == {"points": [], "version": 2}
    m = doc["mission"]
    assert m["version"] == 2 and m["plannedHomePosition"] == [HOME.lat_deg, HOME.lon_deg, HOME.alt_m]
    assert m["cruiseSpeed"] == m["hoverSpeed"] == 0.5
    items = m["items"]
    assert all(it["type"] == "SimpleItem" and len(it["params"]) == 7 for it in items)
    assert [it["doJumpId"] for it in items] == list(range(1, len(items) + 1))
    cmds = [it["command"] for it in items]
    assert cmds[:2] == [22, 178] and cmds[-1] == 20
    assert cmds[2:-1] == [16] * (2 * len(plan.sweeps))
    assert items[1]["params"][:2] == [1.0, 0.5]  # ground speed 0.5 m/s
    wps = [it for it in items if it["command"] == 16]
    assert all(it["frame"] == 3 and it["AltitudeMode"] == 0 and it["Altitude"] == 1.5 for it in wps)
    assert all(it["params"][6] == 1.5 for it in wps)
    # nose-forward yaw: 0 deg (north) on forward sweeps, 180 on backward
    assert [it["params"][3] for it in wps[:4]] == [0.0, 0.0, 180.0, 180.0]


def test_export_terrain_frame():
    doc = plan_to_qgc(_plan(), HOME, altitude_frame="terrain")
    wps = [it for it in doc["mission"]["items"] if it["command"] == 16]
    assert all(it["frame"] == 10 and it["AltitudeMode"] == 3 for it in wps)


@pytest.mark.parametrize("scheme", ["U-20", "3X-40"])
@pytest.mark.parametrize("keep_meta", [True, False])
def test_round_trip(tmp_path, scheme, keep_meta):
    plan = _plan(scheme)
    path = tmp_path / "p.plan"
    write_qgc_plan(path, plan, HOME)
    if not keep_meta:
        doc = json.loads(path.read_text())
        del doc["gprsarTwin"]
        path.write_text(json.dumps(doc))
    back, home = read_qgc_plan(path)
    assert home == HOME
    assert len(back.sweeps) == len(plan.sweeps)
    for a, b in zip(plan.sweeps, back.sweeps):
        assert abs(a.x - b.x) < 0.01 and abs(a.y_start - b.y_start) < 0.01 and abs(a.y_end - b.y_end) < 0.01
        assert a.direction == b.direction and a.index == b.index
    assert back.scheme == scheme
    assert back.speed == pytest.approx(0.5) and back.height_agl == pytest.approx(1.5)
    if keep_meta:
        assert back.area == pytest.approx(plan.area)


def test_multi_flight_files(tmp_path):
    plan = _plan("3X-40", battery=BatterySpec(capacity_wh=150.0, hover_power_w=900.0))
    n_flights = len({s.flight for s in plan.sweeps})
    assert n_flights >= 2
    with pytest.raises(ValueError, match="flight"):
        plan_to_qgc(plan, HOME)
    paths = write_qgc_plans(tmp_path / "m.plan", plan, HOME)
    assert [p.name for p in paths] == [f"m_flight{k}.plan" for k in range(n_flights)]
    back, _ = read_qgc_plans(paths)
    assert [s.flight for s in back.sweeps] == [s.flight for s in plan.sweeps]
    assert np.allclose(back.sweep_x(), plan.sweep_x(), atol=0.01)


def _doc():
    return plan_to_qgc(_plan(), HOME)


def _bad(mutate):
    doc = copy.deepcopy(_doc())
    mutate(doc)
    return doc


@pytest.mark.parametrize("mutate, msg", [
    (lambda d: d.__setitem__("fileType", "Mission"), "fileType"),
    (lambda d: d.__setitem__("version", 3), "version"),
    (lambda d: d.pop("mission"), "mission"),
    (lambda d: d["mission"].pop("items"), "items"),
    (lambda d: d["mission"].pop("plannedHomePosition"), "plannedHomePosition"),
    (lambda d: d["mission"]["items"].insert(2, {"type": "ComplexItem", "complexItemType": "survey"}),
     "ComplexItem .*'survey'"),
    (lambda d: d["mission"]["items"][2].__setitem__("command", 82), "MAV_CMD 82"),
    (lambda d: d["mission"]["items"][2].__setitem__("frame", 1), "frame 1"),
    (lambda d: d["mission"]["items"][2].__setitem__("params", [0, 0, 0]), "3 params"),
    (lambda d: d["mission"]["items"][2].pop("command"), "command"),
    (lambda d: d["mission"]["items"][2].__setitem__("type", "Fancy"), "unknown type"),
    (lambda d: d["mission"].__setitem__("items", d["mission"]["items"][:3]), "waypoint"),
])
def test_malformed_plan_errors(mutate, msg):
    with pytest.raises(QGCPlanError, match=msg):
        qgc_to_plan(_bad(mutate))


def test_east_west_legs_are_rejected():
    # a mission drawn with legs along x (east-west) has no sweep along ENU y
    pts = np.array([[0, 0, 1.5], [10, 0, 1.5], [10, 0.2, 1.5], [0, 0.2, 1.5]])
    lla = enu_to_wgs84(pts, HOME)
    items = [{"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": True,
              "params": [0, 0.2, 0, 0, float(q[0]), float(q[1]), 1.5]} for q in lla]
    doc = {"fileType": "Plan", "version": 1,
           "mission": {"items": items, "plannedHomePosition": [HOME.lat_deg, HOME.lon_deg, HOME.alt_m],
                       "hoverSpeed": 0.5}}
    with pytest.raises(QGCPlanError, match="north-south"):
        qgc_to_plan(doc)


def test_not_json(tmp_path):
    p = tmp_path / "x.plan"
    p.write_text("{not json")
    with pytest.raises(QGCPlanError, match="not valid JSON"):
        read_qgc_plan(p)


def _plan_cli(*args, cwd):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "sim.plan", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=120)


def test_plan_cli(tmp_path):
    r = _plan_cli("--scheme", "U-20", "--area", "4.5x12", "--array", "array-3x4", "--height", "1.5", "--speed",
                  "0.5", "--out", "plan.plan", "--mission-items", "items.json", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["sweeps"] == 25 and s["flights"] == 1 and 10 < s["flight_time_min"] < 16
    back, _ = read_qgc_plan(tmp_path / "plan.plan")
    assert len(back.sweeps) == 25
    items = json.loads((tmp_path / "items.json").read_text())
    assert items["type"] == "MISSION_ITEM_INT" and len(items["items"]) == 2 * 25 + 3
    r = _plan_cli("--scheme", "3X-40", "--area", "4.5x12", "--out", "p.plan", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "flights: 2" in r.stdout and (tmp_path / "p_flight1.plan").exists()
    r = _plan_cli("--scheme", "U-20", "--area", "4.5", cwd=tmp_path)
    assert r.returncode == 2 and "area" in r.stderr
