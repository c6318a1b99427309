"""scenarios.rerun_recording: a small recording is written to .rrd and read back with rerun.chunk.RrdReader."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from rerun.chunk import RrdReader

from gprsar.image import Image3D
from gprsar.scene import Target
from scenarios.rerun_recording import RerunRecorder, target_box


def _entity_rows(path) -> tuple[Counter, dict]:
    rows: Counter = Counter()
    chunks: dict = {}
    for ch in RrdReader(path).stream().to_chunks():
        rows[ch.entity_path] += ch.num_rows
        chunks.setdefault(ch.entity_path, []).append(ch)
    return rows, chunks


def test_small_recording_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    m = 50
    t = np.linspace(0.0, 5.0, m)
    pos = np.column_stack([np.zeros(m), np.linspace(0, 5, m), np.full(m, 1.5)])
    q = np.tile([1.0, 0.0, 0.0, 0.0], (m, 1))
    wind = np.tile([2.0, 0.0, 0.0], (m, 1))
    targets = (Target(label="PMN", shape="disk", x=0.0, y=2.0, depth=0.05, diameter=0.1, height=0.05, id="i"),
               Target(label="box", shape="box", x=0.5, y=3.0, depth=0.1, length=0.2, width=0.1, height=0.05,
                      yaw_deg=45.0, material="dielectric"))
    image = Image3D(x=np.linspace(-1, 1, 8), y=np.linspace(0, 5, 12), z=np.linspace(-0.3, 0.0, 4),
                    data=rng.normal(size=(8, 12, 4)).astype(np.complex64))
    path = tmp_path / "rec.rrd"
    with RerunRecorder(path, recording_id="test-run", name="test") as rec:
        rec.log_area((-1.0, 1.0, 0.0, 5.0), targets)
        rec.log_flight(t, pos, q, wind_enu=wind, planned_path=pos + [0.0, 0.0, 0.1])
        n_ascans = rec.log_ascans(t, rng.normal(size=(m, 64)), 50e-12, max_scans=10)
        rec.log_bscan(0, rng.normal(size=(64, m)))
        rec.log_bscan(1, rng.normal(size=(64, m)))
        n_slices = rec.log_image_slices(image)
        rec.log_detections(np.array([[0.0, 2.0, -0.1], [0.4, 3.1, -0.12]]), np.array([3.0, 1.5]))
    assert n_ascans == 10 and n_slices == 4
    assert path.stat().st_size > 1000
    assert path.read_bytes()[:4] == b"RRF2"  # rerun file magic

    (store,) = RrdReader(path).recordings()
    assert store.recording_id == "test-run"
    rows, chunks = _entity_rows(path)
    assert rows["/world/drone"] == m and rows["/world/wind"] == m and rows["/plots/height_m"] == m
    assert rows["/radar/ascan"] == 10 and rows["/radar/bscan"] == 2 and rows["/image/slice"] == 4
    for e in ("/world/area", "/world/targets", "/world/planned_path", "/world/flown_path", "/world/detections"):
        assert rows[e] == 1, e
    batch = chunks["/world/drone"][0].to_record_batch()
    trans = np.array(batch.column("Transform3D:translation").to_pylist()).reshape(-1, 3)
    np.testing.assert_allclose(trans, pos, rtol=1e-6)
    quat = np.array(batch.column("Transform3D:quaternion").to_pylist()).reshape(-1, 4)
    np.testing.assert_allclose(quat, np.tile([0.0, 0.0, 0.0, 1.0], (m, 1)))  # (w,x,y,z) -> (x,y,z,w)


def test_target_box_geometry():
    c, half, q = target_box(Target(label="b", shape="box", x=1.0, y=2.0, depth=0.1, length=0.4, width=0.2,
                                   height=0.06, yaw_deg=90.0))
    np.testing.assert_allclose(c, [1.0, 2.0, -0.13])
    np.testing.assert_allclose(half, [0.2, 0.1, 0.03])
    np.testing.assert_allclose(q, [0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)])
    _, half, _ = target_box(Target(label="s", shape="sphere", x=0, y=0, depth=0.0, diameter=0.1))
    np.testing.assert_allclose(half, [0.05, 0.05, 0.05])


def test_bad_input_is_rejected(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        RerunRecorder(tmp_path / "missing" / "r.rrd")
    with RerunRecorder(tmp_path / "r.rrd") as rec:
        with pytest.raises(ValueError, match="pos_enu"):
            rec.log_flight(np.arange(3.0), np.zeros((2, 3)), np.tile([1.0, 0, 0, 0], (3, 1)))
        with pytest.raises(ValueError, match="area"):
            rec.log_area((1.0, 0.0, 0.0, 1.0))
        with pytest.raises(ValueError, match="disagree"):
            rec.log_detections(np.zeros((2, 3)), np.zeros(3))
