"""Pre-flight checks: a safe mission passes; each check refuses with its reason; all reasons at once."""

import pytest

from gprsar.geodesy import GeoPoint
from hil.mavlink.preflight import Limits, PreflightError, SurveyArea, check_mission, ensure_safe

HOME = GeoPoint(47.0, 8.0, 400.0)
AREA = SurveyArea(HOME, 0.0, 20.0, 0.0, 10.0, margin_m=5.0)
DLAT, DLON = 1 / 111_195.0, 1 / (111_195.0 * 0.6820)  # deg per m north / east near 47 N (approx.)


def wp(seq, e, n, z=2.0, frame=3, command=16, **kw):
    d = dict(seq=seq, frame=frame, command=command, current=0, autocontinue=1, param1=0.0, param2=0.0,
             param3=0.0, param4=0.0, x=int(round((HOME.lat_deg + n * DLAT) * 1e7)),
             y=int(round((HOME.lon_deg + e * DLON) * 1e7)), z=z)
    d.update(kw)
    return d


def mission(**over):
    items = [wp(0, 0, 0, z=400.0, frame=0), wp(1, 0, 0, z=2.0, command=22),
             dict(wp(2, 0, 0), command=178, frame=2, x=0, y=0, z=0.0, param1=1.0, param2=1.5, param3=-1.0),
             wp(3, 0, 0), wp(4, 20, 10), dict(wp(5, 0, 0), command=20, frame=2, x=0, y=0, z=0.0)]
    for k, v in over.items():
        items[int(k[1:])].update(v)
    return items


OK = dict(required_wh=50.0, available_wh=80.0, gps_raw=6)


def test_safe_mission_passes():
    rep = ensure_safe(mission(), AREA, Limits(agl_min_m=1.0, agl_max_m=5.0), **OK)
    assert rep.ok and "OK" in str(rep)


@pytest.mark.parametrize("over, kw, check, text", [
    ({"i4": wp(4, 40, 10)}, {}, "geofence", "outside the survey area"),
    ({"i3": {"z": 0.5}}, {}, "agl", "0.50 m above home"),
    ({"i3": {"z": 8.0, "frame": 10}}, {}, "agl", "above terrain"),
    ({"i2": {"param2": 9.0}}, {}, "speed", "9.00 m/s"),
    ({}, {"available_wh": 55.0}, "battery", "only 44.0 Wh usable (55.0 Wh less the 20% reserve)"),
    ({}, {"gps_raw": 5}, "rtk", "GPS_FIX_TYPE_RTK_FLOAT"),
    ({}, {"gps_raw": None}, "rtk", "no GPS_RAW_INT"),
])
def test_each_check_refuses(over, kw, check, text):
    items = mission()
    for k, v in over.items():
        i = int(k[1:])
        items[i] = v if "seq" in v else {**items[i], **v}
    with pytest.raises(PreflightError) as e:
        ensure_safe(items, AREA, Limits(agl_min_m=1.0, agl_max_m=5.0), **(OK | kw))
    (f,) = e.value.report.failures
    assert f.check == check and text in str(f)


def test_all_reasons_at_once():
    items = mission()
    items[3]["z"] = 50.0
    items[4] = wp(4, -30, 10)
    rep = check_mission(items, AREA, Limits(), required_wh=90.0, available_wh=80.0, gps_raw=3)
    assert {f.check for f in rep.failures} == {"agl", "geofence", "battery", "rtk"}
    assert "item 3" in str(rep) and "item 4" in str(rep)
