"""`gprtwin export`: each export opened with an independent reader (json against RFC 7946, xml.etree for KML,
rasterio for GeoTIFF, VTK's own XML reader, segyio) puts a known target where PROJ's own ENU pipeline says, to 1 cm."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pyproj
import pytest
import rasterio
import segyio

from gprsar.geodesy import GeoPoint, GeoReference
from gprsar.image import Image3D
from gprsar.io.dataset import DatasetWriter
from gprsar.io.export import ExportError, export_run
from gprsar.io.export.segy_bscan import dt_to_header_ps
from gprsar.io.image import write_image
from scenarios.cli import main as cli_main

HOME = GeoPoint(40.6, -3.9, 700.0)
TARGET = (4.5, 9.0, -0.15)  # ENU [m]: a voxel centre and a detection
DX, DZ = 0.05, 0.05


def proj_enu_to(home: GeoPoint, target: str) -> pyproj.Transformer:
    """PROJ's independent ENU (topocentric) -> `target` ("utm +zone=30", "longlat") pipeline."""
    return pyproj.Transformer.from_pipeline(
        f"+proj=pipeline +step +inv +proj=topocentric +ellps=WGS84 +lat_0={home.lat_deg} +lon_0={home.lon_deg} "
        f"+h_0={home.alt_m} +step +inv +proj=cart +ellps=WGS84 +step +proj={target} +ellps=WGS84")


def lonlat_to_enu(lon: float, lat: float, h: float) -> np.ndarray:
    """PROJ's WGS-84 lon/lat/h [deg, m] -> ENU around HOME [m] (pymap3d not involved)."""
    t = proj_enu_to(HOME, "longlat")
    e, n, u = t.transform(lon, lat, h, direction="INVERSE")
    return np.array([e, n, u])


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    run = tmp_path_factory.mktemp("runs") / "synthetic"
    run.mkdir()
    ref = GeoReference(HOME)
    x = np.round(np.arange(0.0, 6.0 + 1e-9, DX), 6)
    y = np.round(np.arange(0.0, 12.0 + 1e-9, DX), 6)
    z = np.round(np.arange(-0.5, 0.0 + 1e-9, DZ), 6)
    data = np.random.default_rng(1).uniform(0.0, 0.1, (x.size, y.size, z.size)).astype(np.float32)
    ijk = tuple(int(np.argmin(np.abs(a - v))) for a, v in zip((x, y, z), TARGET))
    data[ijk] = 1.0
    mask = np.ones((x.size, y.size), bool)
    mask[:5, :] = False
    img = Image3D(x=x, y=y, z=z, data=data, mask=mask)
    write_image(run / "image.h5", {"psm": img}, "psm", attrs=ref.to_attrs())
    dets = [{"x": TARGET[0], "y": TARGET[1], "z": TARGET[2], "extent_x": 0.1, "extent_y": 0.1, "extent_z": 0.05,
             "score": 1.0, "n_voxels": 9},
            {"x": 1.0, "y": 2.0, "z": -0.3, "extent_x": 0.1, "extent_y": 0.1, "extent_z": 0.05, "score": 0.4,
             "n_voxels": 4}]
    (run / "detections.json").write_text(json.dumps(dets))
    n, ns = 40, 64
    yy = np.linspace(0.0, 12.0, n)
    tx = np.column_stack([np.full(n, TARGET[0]), yy, np.full(n, 0.5)])
    rx = tx + np.array([0.1, 0.0, 0.0])
    samples = np.random.default_rng(2).normal(size=(2 * n, ns)).astype(np.float32)
    with DatasetWriter(run / "dataset.h5", channels=np.array([[0, 0], [0, 1]]), tx_offset_body=np.zeros((1, 3)),
                       rx_offset_body=np.array([[0.0, -0.1, 0.0], [0.0, 0.1, 0.0]]), dt=25e-12, t0=-1e-10,
                       f_min=1e9, f_max=3e9, n_samples=ns, attrs=ref.to_attrs(), optional=("sweep",)) as w:
        w.append(samples, np.arange(2.0 * n), np.repeat([0, 1], n).astype(np.int16), np.vstack([tx, tx]),
                 np.vstack([rx, rx - [0.2, 0, 0]]), np.zeros(2 * n, np.uint8),
                 sweep=np.tile(np.repeat([0, 1], n // 2), 2).astype(np.int32))
    return run, img, ijk, samples, tx, rx


def test_geojson_is_rfc7946_and_places_the_target_to_1_cm(run_dir):
    run = run_dir[0]
    (path,) = export_run(run, ["geojson"])
    fc = json.loads(path.read_text())
    assert fc["type"] == "FeatureCollection" and "crs" not in fc  # RFC 7946 section 4: no crs member
    assert len(fc["bbox"]) == 4 and fc["bbox"][0] <= fc["bbox"][2] and fc["bbox"][1] <= fc["bbox"][3]
    assert len(fc["features"]) == 2
    for f in fc["features"]:
        assert f["type"] == "Feature" and f["geometry"]["type"] == "Point"
        lon, lat, h = f["geometry"]["coordinates"]  # RFC 7946 3.1.1: longitude, latitude, height
        assert -180 <= lon <= 180 and -90 <= lat <= 90
        assert {"score", "depth_m"} <= set(f["properties"])
    f0 = fc["features"][0]
    assert f0["properties"]["score"] == 1.0 and f0["properties"]["depth_m"] == pytest.approx(0.15)
    enu = lonlat_to_enu(*f0["geometry"]["coordinates"])
    assert np.linalg.norm(enu - TARGET) < 0.01


def test_kml_placemarks_place_the_target_to_1_cm(run_dir):
    run = run_dir[0]
    (path,) = export_run(run, ["kml"])
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    pms = ET.parse(path).getroot().findall(".//k:Placemark", ns)
    assert len(pms) == 2
    lon, lat, _ = (float(v) for v in pms[0].find(".//k:coordinates", ns).text.split(","))
    data = {d.get("name"): float(d.find("k:value", ns).text) for d in pms[0].findall(".//k:Data", ns)}
    assert data["score"] == 1.0 and data["depth_m"] == pytest.approx(0.15)
    enu = lonlat_to_enu(lon, lat, HOME.alt_m + TARGET[2])
    assert np.hypot(enu[0] - TARGET[0], enu[1] - TARGET[1]) < 0.01


@pytest.mark.parametrize("crs", [None, "utm"])
def test_geotiff_opens_with_crs_and_transform_and_places_the_target_to_1_cm(run_dir, tmp_path, crs):
    run, img, (i, j, k), *_ = run_dir
    (path,) = export_run(run, ["geotiff"], tmp_path, crs=crs)
    with rasterio.open(path) as ds:
        assert ds.count == img.z.size and ds.crs is not None and ds.crs.is_projected
        band = ds.read(k + 1)
        assert band.shape == (img.y.size, img.x.size)
        row, col = np.unravel_index(np.nanargmax(band), band.shape)
        assert band[row, col] == 1.0 and np.isnan(band[0, 0])  # outside the support: nodata
        e, n = ds.xy(row, col)  # centre of the brightest pixel, in the file's CRS
        file_crs = pyproj.CRS.from_wkt(ds.crs.to_wkt())
        assert f"{img.z[k]:.4f}" in ds.descriptions[k]
    if crs == "utm":  # against PROJ's own ENU -> UTM pipeline
        e_ref, n_ref, _ = proj_enu_to(HOME, "utm +zone=30").transform(*TARGET)
    else:  # the file's CRS, read back by GDAL, applied to PROJ's lon/lat of the target
        lon, lat, _ = proj_enu_to(HOME, "longlat").transform(*TARGET)
        e_ref, n_ref = pyproj.Transformer.from_crs("EPSG:4326", file_crs, always_xy=True).transform(lon, lat)
    assert np.hypot(e - e_ref, n - n_ref) < 0.01


def test_vti_opens_in_vtk_with_the_target_at_its_enu_position(run_dir, tmp_path):
    vtk = pytest.importorskip("vtk")
    run, img, *_ = run_dir
    (path,) = export_run(run, ["vtk"], tmp_path)
    reader = vtk.vtkXMLImageDataReader()
    reader.SetFileName(str(path))
    reader.Update()
    grid = reader.GetOutput()
    assert grid.GetDimensions() == img.data.shape
    from vtk.util.numpy_support import vtk_to_numpy

    mag = vtk_to_numpy(grid.GetPointData().GetArray("magnitude"))
    p = np.array(grid.GetPoint(int(np.argmax(mag))))
    assert np.linalg.norm(p - TARGET) < 0.01
    assert np.allclose(mag.reshape(img.data.shape[::-1]).transpose(2, 1, 0), img.data)
    fd = grid.GetFieldData()
    assert fd.GetArray("home_lat_deg").GetValue(0) == HOME.lat_deg


@pytest.mark.parametrize("crs", [None, "utm"])
def test_segy_has_scaled_sampling_and_antenna_coordinates_to_1_cm(run_dir, tmp_path, crs):
    run, _, _, samples, tx, rx = run_dir
    files = export_run(run, ["segy"], tmp_path, crs=crs)
    assert [p.name for p in files] == ["bscans_ch00.sgy", "bscans_ch01.sgy"]
    with segyio.open(files[0], ignore_geometry=True) as f:
        assert f.tracecount == tx.shape[0] and f.bin[segyio.BinField.Interval] == 25  # 25 ps
        assert f.samples[1] - f.samples[0] == pytest.approx(0.025)  # "ms" read as ns: 25 ps
        assert np.array_equal(f.trace.raw[:], samples[: tx.shape[0]])
        h = f.header[7]
        assert h[segyio.TraceField.SourceGroupScalar] == -100 and h[segyio.TraceField.DelayRecordingTime] == 0
        sx, sy = h[segyio.TraceField.SourceX] / 100, h[segyio.TraceField.SourceY] / 100
        gx, gy = h[segyio.TraceField.GroupX] / 100, h[segyio.TraceField.GroupY] / 100
        assert h[segyio.TraceField.FieldRecord] == 0 and f.header[25][segyio.TraceField.FieldRecord] == 1
        assert h[segyio.TraceField.offset] == 10  # cm
    target = "utm +zone=30" if crs == "utm" else None
    for (ex, ey), pos in (((sx, sy), tx[7]), ((gx, gy), rx[7])):
        if target is None:
            ref_e, ref_n = pos[0], pos[1]  # local TM: easting/northing = ENU x/y
        else:
            ref_e, ref_n, _ = proj_enu_to(HOME, target).transform(*pos)
        assert np.hypot(ex - ref_e, ey - ref_n) < 0.01


def test_dt_must_be_whole_picoseconds():
    assert dt_to_header_ps(50e-12) == 50
    with pytest.raises(ValueError, match="picoseconds"):
        dt_to_header_ps(12.5e-12)


def test_cli_export_and_a_run_without_anchor_is_exit_2(run_dir, tmp_path, capsys):
    run = run_dir[0]
    out = tmp_path / "exp"
    assert cli_main(["export", str(run), "--to", "geojson,kml", "--to", "geotiff", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["depth_slices.tif", "detections.geojson", "detections.kml"]
    old = tmp_path / "old"
    old.mkdir()
    img = Image3D(x=np.arange(3.0), y=np.arange(4.0), z=np.arange(2.0), data=np.ones((3, 4, 2), np.float32))
    write_image(old / "image.h5", {"psm": img}, "psm")
    assert cli_main(["export", str(old), "--to", "geojson"]) == 2
    assert cli_main(["export", str(run), "--to", "shapefile"]) == 2
    with pytest.raises(ExportError, match="geodetic anchor"):
        export_run(old, ["geotiff"])
