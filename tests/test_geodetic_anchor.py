"""The geodetic anchor (gprsar.geodesy.GeoReference): UTM against PROJ's own ENU pipeline, the grid convergence,
the local TM, and the root attributes of dataset.h5 / image.h5 (old files without them still read)."""

from __future__ import annotations

import numpy as np
import pyproj
import pytest

from gprsar.geodesy import GEO_ATTRS, LOCAL_TM, GeoPoint, GeoReference, utm_epsg
from gprsar.image import Image3D
from gprsar.io.dataset import DatasetWriter, read_dataset
from gprsar.io.image import read_image, write_image

HOME = GeoPoint(40.6, -3.9, 700.0)  # the scenario default home


def proj_enu_to(home: GeoPoint, target: str) -> pyproj.Transformer:
    """PROJ's independent ENU (topocentric) -> `target` pipeline ("utm +zone=30" or "longlat")."""
    return pyproj.Transformer.from_pipeline(
        f"+proj=pipeline +step +inv +proj=topocentric +ellps=WGS84 +lat_0={home.lat_deg} +lon_0={home.lon_deg} "
        f"+h_0={home.alt_m} +step +inv +proj=cart +ellps=WGS84 +step +proj={target} +ellps=WGS84")


def test_utm_of_a_known_point_matches_pyproj_to_1_cm_and_the_convergence_is_handled():
    ref = GeoReference(HOME, "EPSG:32630")
    p = np.array([6.0, 12.0, -0.15])  # far corner of a 12 m lane
    e_ref, n_ref, h_ref = proj_enu_to(HOME, "utm +zone=30").transform(*p)
    got = ref.enu_to_crs(p)
    assert np.hypot(got[0] - e_ref, got[1] - n_ref) < 0.01 and abs(got[2] - h_ref) < 0.01
    assert np.allclose(ref.crs_to_enu(got), p, atol=1e-6)
    conv = ref.grid_convergence_deg()
    assert 0.5 < abs(conv) < 0.7  # about 0.59 deg at -3.9 deg longitude, 0.9 deg west of the zone's meridian
    # without the rotation (home's UTM plus the ENU offset) the corner is off by ~12 cm, two image cells
    home_en = ref.enu_to_crs(np.zeros(3))
    naive = home_en[:2] + p[:2]
    assert np.hypot(naive[0] - e_ref, naive[1] - n_ref) > 0.05


def test_local_tm_equals_enu_over_a_survey():
    ref = GeoReference(HOME)
    assert ref.crs == LOCAL_TM and ref.grid_convergence_deg() == pytest.approx(0.0, abs=1e-9)
    p = np.array([[-50.0, -50.0, 0.0], [50.0, 50.0, -0.3], [6.0, 12.0, 0.0]])
    got = ref.enu_to_crs(p)
    assert np.max(np.abs(got[:, :2] - p[:, :2])) < 1e-4  # 100 m box: below 0.1 mm
    assert np.allclose(got[:, 2] - HOME.alt_m, p[:, 2], atol=1e-3)


def test_utm_zone_and_bad_crs():
    assert utm_epsg(HOME) == "EPSG:32630" and utm_epsg(GeoPoint(-33.9, 18.4)) == "EPSG:32734"
    assert GeoReference(HOME).with_crs("utm").crs == "EPSG:32630"
    with pytest.raises(ValueError, match="not a projected CRS"):
        GeoReference(HOME, "EPSG:4326")
    with pytest.raises(ValueError, match="unknown CRS"):
        GeoReference(HOME, "EPSG:99999999")


def test_horizontal_affine_carries_rotation_and_scale():
    ref = GeoReference(HOME, "EPSG:32630")
    a, resid = ref.horizontal_affine(np.array([-6.0, 6.0]), np.array([0.0, 12.0]))
    assert resid < 1e-5
    angle = np.degrees(np.arctan2(a[1, 0], a[0, 0]))
    assert angle == pytest.approx(ref.grid_convergence_deg(), abs=1e-4)


def _write_small_dataset(path, attrs):
    with DatasetWriter(path, channels=np.array([[0, 0]]), tx_offset_body=np.zeros((1, 3)),
                       rx_offset_body=np.zeros((1, 3)), dt=5e-11, t0=0.0, f_min=1e9, f_max=3e9, n_samples=8,
                       attrs=attrs, optional=()) as w:
        w.append(np.zeros((2, 8), np.float32), np.arange(2.0), np.zeros(2, np.int16), np.zeros((2, 3)),
                 np.zeros((2, 3)), np.zeros(2, np.uint8))


def test_anchor_round_trips_through_dataset_and_image_and_old_files_read(tmp_path):
    ref = GeoReference(HOME, "EPSG:32630")
    _write_small_dataset(tmp_path / "d.h5", {"creator": "test", **ref.to_attrs()})
    attrs = read_dataset(tmp_path / "d.h5").attrs
    assert set(GEO_ATTRS) <= set(attrs) and GeoReference.from_attrs(attrs) == ref
    _write_small_dataset(tmp_path / "old.h5", {"creator": "test"})
    assert GeoReference.from_attrs(read_dataset(tmp_path / "old.h5").attrs) is None
    img = Image3D(x=np.arange(3.0), y=np.arange(4.0), z=-np.arange(2.0)[::-1], data=np.ones((3, 4, 2), np.float32))
    write_image(tmp_path / "i.h5", {"psm": img}, "psm", attrs=GeoReference(HOME).to_attrs())
    assert GeoReference.from_attrs(read_image(tmp_path / "i.h5").meta) == GeoReference(HOME)
    write_image(tmp_path / "i_old.h5", {"psm": img}, "psm")
    assert GeoReference.from_attrs(read_image(tmp_path / "i_old.h5").meta) is None
