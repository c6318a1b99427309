"""End to end: a tiny scenario through plan -> fly -> trigger -> synthesize -> record -> process -> score -> report."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from gprsar.io.dataset import read_dataset
from gprsar.io.image import read_image
from scenarios.process import main as process_main
from scenarios.report_schema import validate_report
from scenarios.runner import run_scenario
from scenarios.schema import load_scenario

TINY = Path(__file__).parent / "data" / "scenarios" / "tiny.toml"


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "tiny"
    report = run_scenario(load_scenario(TINY), out, show=False)
    return out, report


def test_report_validates_and_holds_every_section(tiny_run):
    out, report = tiny_run
    validate_report(report)
    on_disk = json.loads((out / "report.json").read_text())
    validate_report(on_disk)
    assert on_disk["scenario"] == "tiny" and on_disk["seed"] == 3 and on_disk["scheme"] == "U-10"
    assert [t["id"] for t in on_disk["targets"]] == ["m", "p"]
    for stage in ("plan", "fly", "trigger", "synthesize+record", "process+detect+score", "report"):
        assert on_disk["timing_s"][stage] >= 0.0
    assert on_disk["timing_s"]["total"] >= sum(v for k, v in on_disk["timing_s"].items() if k != "total") - 1e-6
    assert on_disk["flight"]["sweeps"] == 17 and on_disk["flight"]["flights"] == 1


def test_run_writes_every_output_file(tiny_run):
    out, _ = tiny_run
    for name in ("report.json", "report.md", "dataset.h5", "image.h5", "recording.rrd", "detections.json",
                 "detections.geojson", "metrics.json", "flight_log.npz", "trigger_timeline.npz"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    figs = out / "figures"
    for name in ("path.png", "flight_profile.png", "samples_per_cell.png", "horizontal_cuts.png", "vertical_cut.png", "detections.png",
                 "pscr.png"):
        assert (figs / name).stat().st_size > 1000, name
    assert len(list((figs / "bscans").glob("*.png"))) == 17  # one B-scan per sweep
    md = (out / "report.md").read_text()
    assert "metal disk" in md and "plastic disk" in md and "figures/horizontal_cuts.png" in md


def test_dataset_holds_measured_positions_and_truth(tiny_run):
    out, report = tiny_run
    rec = read_dataset(out / "dataset.h5")
    assert rec.n_scans == report["radar"]["a_scans"]
    assert rec.truth is not None and [t.id for t in rec.truth["targets"]] == ["m", "p"]
    err = np.linalg.norm(rec.tx_pos - rec.truth["tx_pos"], axis=1)
    # measured = RTK + estimated attitude + lever arm: cm-level, never identical to the truth
    assert 1e-4 < np.median(err) < 0.05
    with h5py.File(out / "dataset.h5") as f:
        assert f.attrs["format"] == "gprsar-dataset" and f.attrs["scenario"] == "tiny"


def test_metal_target_focuses_and_is_found(tiny_run):
    out, report = tiny_run
    m = report["targets"][0]
    assert m["detected"] and m["position_error_m"] < 0.1
    assert m["pscr_db"]["psm"] > 12.0
    img = read_image(out / "image.h5")
    i, j, k = np.unravel_index(np.argmax(img.data), img.data.shape)
    assert abs(img.x[i] - 0.5) <= 0.15 and abs(img.y[j] - 1.0) <= 0.15  # the metal disk is the brightest


def test_run_is_anchored_on_the_earth_and_every_export_places_the_metal_disk(tiny_run, tmp_path):
    import pyproj
    import rasterio
    import segyio

    from gprsar.geodesy import GeoReference
    from gprsar.io.export import FORMATS, export_run

    out, report = tiny_run
    s = load_scenario(TINY)
    with h5py.File(out / "dataset.h5") as f:
        ref = GeoReference.from_attrs(dict(f.attrs))
    assert ref is not None and ref.home.lat_deg == s.flight.home_lat and ref.crs == "local-tm"
    assert GeoReference.from_attrs(read_image(out / "image.h5").meta) == ref  # process_dataset carries it over
    h = ref.home
    enu = (f"+proj=pipeline +step +inv +proj=topocentric +ellps=WGS84 +lat_0={h.lat_deg} +lon_0={h.lon_deg} "
           f"+h_0={h.alt_m} +step +inv +proj=cart +ellps=WGS84")  # PROJ's own ENU, independent of pymap3d
    enu_to_utm = pyproj.Transformer.from_pipeline(enu + " +step +proj=utm +zone=30 +ellps=WGS84")
    enu_to_ll = pyproj.Transformer.from_pipeline(enu + " +step +proj=longlat +ellps=WGS84")
    dets = json.loads((out / "detections.json").read_text())
    feats = json.loads((out / "detections.geojson").read_text())["features"]  # written by the run itself
    assert len(feats) == len(dets) >= 1
    for d, f in zip(dets, feats):
        lon, lat, _ = enu_to_ll.transform(d["x"], d["y"], d["z"])
        assert np.hypot((f["geometry"]["coordinates"][0] - lon) * 84.5e3,
                        (f["geometry"]["coordinates"][1] - lat) * 111.0e3) < 0.01
    files = export_run(out, FORMATS, tmp_path, crs="utm")
    m = s.scene.targets[0]
    img = read_image(out / "image.h5")
    e, n, _ = enu_to_utm.transform(m.x, m.y, -m.depth)
    with rasterio.open(tmp_path / "depth_slices.tif") as ds:
        col, row = ~ds.transform @ (e, n)  # the disk's pixel, from PROJ's UTM of its true position
        dx = img.x[1] - img.x[0]
        assert abs(img.x[0] - dx / 2 + col * dx - m.x) < 0.01
        assert abs(img.y[-1] + dx / 2 - row * dx - m.y) < 0.01
    with segyio.open(tmp_path / "bscans_ch00.sgy", ignore_geometry=True) as f:
        assert f.bin[segyio.BinField.Interval] == round(s.radar.dt * 1e12)
    rec = read_dataset(out / "dataset.h5", with_truth=False)
    assert sum(segyio.open(p, ignore_geometry=True).tracecount for p in files if p.suffix == ".sgy") == rec.n_scans
    assert (tmp_path / "image.vti").stat().st_size > 0 and (tmp_path / "detections.kml").is_file()


def test_processing_the_runs_dataset_with_its_recorded_config_gives_its_image(tiny_run, tmp_path):
    out, report = tiny_run
    run_img = read_image(out / "image.h5")
    assert run_img.mask is not None  # the support mask survives the round trip (it was lost before)
    assert process_main(["--dataset", str(out / "dataset.h5"), "--out", str(tmp_path), "--config",
                         str(out / "image.h5"), "--no-figures"]) == 0
    again = read_image(tmp_path / "image.h5")
    assert np.array_equal(again.data, run_img.data) and np.array_equal(again.mask, run_img.mask)
    dets = json.loads((tmp_path / "detections.json").read_text())
    assert dets == json.loads((out / "detections.json").read_text())


def test_cli_scenario_user_error_is_exit_2_without_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.read_text().replace('scheme = "U-10"', 'scheme = "Z-10"'))
    p = subprocess.run([sys.executable, "-m", "scenarios.cli", "scenario", str(bad), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert "flight.scheme" in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "o").exists()


def test_a_ground_station_plan_is_flown_in_the_scenario_frame(tmp_path):
    from gprsar.geodesy import GeoPoint, enu_to_wgs84
    from gprsar.radar.array_presets import array_preset
    from scenarios.runner import survey_plan
    from sim.plan.qgc_plan import write_qgc_plan

    s = load_scenario(TINY)
    geometry = array_preset(s.radar.array)
    planned = survey_plan(s, geometry, 13.5)
    # the ground station's home lies 3 m east and 2 m north of the scenario's ENU origin
    here = GeoPoint(s.flight.home_lat, s.flight.home_lon, s.flight.home_alt)
    lat, lon, alt = enu_to_wgs84(np.array([3.0, 2.0, 0.0]), here)
    moved = [dataclasses.replace(sw, x=sw.x - 3.0, y_start=sw.y_start - 2.0, y_end=sw.y_end - 2.0)
             for sw in planned.sweeps]
    write_qgc_plan(tmp_path / "drawn.plan", dataclasses.replace(planned, sweeps=tuple(moved)),
                   GeoPoint(lat, lon, alt))
    toml = TINY.read_text().replace('[flight]\n', f'[flight]\nplan_file = "{tmp_path / "drawn.plan"}"\n')
    (tmp_path / "s.toml").write_text(toml)
    flown = survey_plan(load_scenario(tmp_path / "s.toml"), geometry, 13.5)
    assert len(flown.sweeps) == len(planned.sweeps)
    for a, b in zip(flown.sweeps, planned.sweeps):
        assert abs(a.x - b.x) < 0.01 and abs(a.y_start - b.y_start) < 0.01 and abs(a.y_end - b.y_end) < 0.01


def test_missing_plan_file_is_a_clear_error(tmp_path):
    from gprsar.radar.array_presets import array_preset
    from scenarios.runner import survey_plan

    (tmp_path / "s.toml").write_text(TINY.read_text().replace('[flight]\n', '[flight]\nplan_file = "nope.plan"\n'))
    with pytest.raises(FileNotFoundError, match="plan_file"):
        survey_plan(load_scenario(tmp_path / "s.toml"), array_preset("single-1x2"), 13.5)
