"""gprsar.io.dataset: HDF5 round trip, chunked appends, layout validation and the live (SWMR) reader."""

from __future__ import annotations

import dataclasses
import threading
import warnings

import h5py
import numpy as np
import pytest

from gprsar.io import flags as fl
from gprsar.io.dataset import (
    FORMAT_VERSION,
    TARGET_FLOAT_COLUMNS,
    TARGET_STR_COLUMNS,
    DatasetFormatError,
    DatasetReader,
    DatasetWriter,
    IncompleteDatasetWarning,
    iter_chunks,
    read_dataset,
    scene_from_dict,
    scene_from_json,
    scene_to_json,
    targets_from_table,
    targets_to_table,
    write_dataset,
)
from gprsar.io.records import ScanRecords
from gprsar.radar.array_presets import array_preset
from gprsar.scene import Clutter, Scene, SoilLayer, Surface, Target, Terrain

PER_SCAN = ("samples", "time", "channel", "tx_pos", "rx_pos", "flags", "raw_samples", "attitude", "height_agl",
            "sweep", "direction")


def make_scene() -> Scene:
    targets = (
        Target(label="PMN-1", shape="disk", x=0.5, y=1.25, depth=0.05, diameter=0.112, height=0.056, id="i"),
        Target(label="wood box", shape="box", x=-0.3, y=2.0, depth=0.1, material="dielectric", eps_r=2.1,
               sigma=1e-3, length=0.2, width=0.1, height=0.07, yaw_deg=30.0, tilt_deg=5.0, id="xv"),
        Target(label="PMN layered", shape="disk", x=0.9, y=0.4, depth=0.03, material="dielectric", eps_r=6.0,
               diameter=0.115, height=0.046, interior=((0.004, 6.0), (0.008, 1.4), (0.034, 5.0)), id="iv"),
        Target(label="pipe", shape="cylinder", x=0.0, y=0.0, depth=0.2, diameter=0.05, length=0.6, yaw_deg=90.0),
    )
    return Scene(
        layers=(SoilLayer(eps_r=4.5, sigma=0.01, thickness=0.3), SoilLayer(eps_r=9.0, sigma=0.02)),
        terrain=Terrain(kind="ruts", rut_depth=0.05, rut_centres_x=(-0.7, 0.7)),
        surface=Surface(rms_height=0.01, correlation_length=0.08),
        clutter=Clutter(density=20.0),
        targets=targets,
    )


def make_records(n: int = 97, ns: int = 64, *, raw: bool = True, optional: bool = True, truth: bool = True,
                 seed: int = 1) -> ScanRecords:
    rng = np.random.default_rng(seed)
    geo = array_preset("array-3x4")
    c = len(geo.channels)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    scene = make_scene()
    flags = rng.integers(0, 3, n).astype(np.uint8) | (rng.integers(0, 2, n).astype(np.uint8) * fl.LINK_GAP)
    flags[::7] |= fl.CORRUPT_FRAME | fl.OFF_SWEEP
    height = 1.5 + 0.02 * rng.normal(size=n)
    height[::11] = np.nan
    rec = ScanRecords(
        samples=rng.normal(size=(n, ns)).astype(np.float32),
        time=np.cumsum(rng.uniform(0.01, 0.05, n)),
        channel=(np.arange(n) % c).astype(np.int16),
        tx_pos=rng.normal(size=(n, 3)),
        rx_pos=rng.normal(size=(n, 3)),
        flags=flags,
        channels=geo.channels.astype(np.int16),
        tx_offset_body=geo.tx_offset_body.astype(np.float64),
        rx_offset_body=geo.rx_offset_body.astype(np.float64),
        dt=50e-12, t0=-1.0e-9, f_min=1.0e9, f_max=3.0e9,
        attrs={"scenario": "landmines-u20", "seed": 42, "creator": "test", "snr_db": 30.5, "noisy": True},
    )
    if raw:
        rec.raw_samples = rng.normal(size=(n, 2 * ns)).astype(np.float32)
        rec.raw_dt = 1 / 6e9
        rec.mseq_code = np.where(rng.random(511) < 0.5, -1, 1).astype(np.int8)
    if optional:
        rec.attitude = q
        rec.height_agl = height
        rec.sweep = (np.arange(n) // 30).astype(np.int32)
        rec.direction = np.where(np.arange(n) % 30 < 25, 1, 0).astype(np.int8)
    if truth:
        m = 41
        rec.truth = {
            "tx_pos": rec.tx_pos + 0.01 * rng.normal(size=(n, 3)),
            "rx_pos": rec.rx_pos + 0.01 * rng.normal(size=(n, 3)),
            "targets": scene.targets,
            "scene": scene,
            "flight": {"t": np.linspace(0, 4, m), "pos_enu": rng.normal(size=(m, 3)),
                       "q_body_to_enu": np.tile([1.0, 0, 0, 0], (m, 1)), "vel_enu": rng.normal(size=(m, 3)),
                       "measured_t": np.linspace(0, 4, 9), "measured_pos_enu": rng.normal(size=(9, 3))},
        }
    return rec


def assert_records_equal(a: ScanRecords, b: ScanRecords) -> None:
    for k in PER_SCAN + ("channels", "tx_offset_body", "rx_offset_body", "mseq_code"):
        va, vb = getattr(a, k), getattr(b, k)
        if va is None or vb is None:
            assert va is None and vb is None, k
            continue
        va, vb = np.asarray(va), np.asarray(vb)
        assert va.dtype == vb.dtype, (k, va.dtype, vb.dtype)
        np.testing.assert_array_equal(va, vb, err_msg=k)
    for k in ("dt", "t0", "f_min", "f_max", "raw_dt"):
        assert getattr(a, k) == getattr(b, k), k
    assert a.attrs == b.attrs
    assert (a.truth is None) == (b.truth is None)
    if a.truth is not None:
        assert set(a.truth) == set(b.truth)
        for k in ("tx_pos", "rx_pos"):
            np.testing.assert_array_equal(a.truth[k], b.truth[k])
        assert a.truth["targets"] == b.truth["targets"]
        assert a.truth["scene"] == b.truth["scene"]
        assert set(a.truth["flight"]) == set(b.truth["flight"])
        for k, v in a.truth["flight"].items():
            np.testing.assert_array_equal(v, b.truth["flight"][k], err_msg=k)


def writer_for(path, rec: ScanRecords, **kw) -> DatasetWriter:
    optional = tuple(k for k in ("attitude", "height_agl", "sweep", "direction") if getattr(rec, k) is not None)
    raw = rec.raw_samples is not None
    return DatasetWriter(path, channels=rec.channels, tx_offset_body=rec.tx_offset_body,
                         rx_offset_body=rec.rx_offset_body, dt=rec.dt, t0=rec.t0, f_min=rec.f_min, f_max=rec.f_max,
                         n_samples=rec.samples.shape[1], attrs=rec.attrs,
                         raw_n_samples=rec.raw_samples.shape[1] if raw else None, raw_dt=rec.raw_dt,
                         mseq_code=rec.mseq_code, optional=optional, **kw)


def rows(rec: ScanRecords, a: int, b: int) -> tuple[list, dict]:
    pos = [getattr(rec, k)[a:b] for k in ("samples", "time", "channel", "tx_pos", "rx_pos", "flags")]
    kw = {k: getattr(rec, k)[a:b] for k in ("raw_samples", "attitude", "height_agl", "sweep", "direction")
          if getattr(rec, k) is not None}
    return pos, kw


# --------------------------------------------------------------------------- round trips

def test_round_trip_all_fields(tmp_path):
    rec = make_records()
    path = tmp_path / "d.h5"
    write_dataset(path, rec, chunk_rows=8)  # several chunks of appends
    back = read_dataset(path)
    assert_records_equal(rec, back)
    assert isinstance(back.truth["scene"], Scene)
    assert all(isinstance(t, Target) for t in back.truth["targets"])
    assert back.attrs["seed"] == 42 and isinstance(back.attrs["seed"], int)
    assert back.attrs["noisy"] is True


def test_round_trip_minimal_core_only(tmp_path):
    rec = make_records(raw=False, optional=False, truth=False)
    rec.attrs = {}
    write_dataset(tmp_path / "d.h5", rec)
    back = read_dataset(tmp_path / "d.h5")
    assert_records_equal(rec, back)
    assert back.attitude is None and back.raw_samples is None and back.truth is None


def test_read_options_skip_truth_and_raw(tmp_path):
    rec = make_records()
    write_dataset(tmp_path / "d.h5", rec)
    back = read_dataset(tmp_path / "d.h5", with_truth=False, with_raw=False)
    assert back.truth is None and back.raw_samples is None and back.mseq_code is None and back.raw_dt is None
    np.testing.assert_array_equal(back.samples, rec.samples)


def test_compressed_round_trip(tmp_path):
    rec = make_records(n=50)
    write_dataset(tmp_path / "d.h5", rec, compression="gzip")
    assert_records_equal(rec, read_dataset(tmp_path / "d.h5"))


def test_append_in_uneven_chunks_with_truth_written_first(tmp_path):
    rec = make_records(n=60)
    path = tmp_path / "d.h5"
    with writer_for(path, rec, chunk_rows=7) as w:
        w.write_truth(**rec.truth)
        for a, b in ((0, 1), (1, 1), (1, 20), (20, 33), (33, 60)):
            pos, kw = rows(rec, a, b)
            assert w.append(*pos, **kw) == b
        assert w.n_scans == 60
    assert_records_equal(rec, read_dataset(path))
    with h5py.File(path, "r") as f:
        assert f.attrs["n_scans_complete"] == 60 and f.attrs["writer_open"] == 0
        assert f["scans/samples"].chunks == (7, rec.samples.shape[1])


def test_truth_written_after_appends_is_deferred_to_close(tmp_path):
    rec = make_records(n=30)
    path = tmp_path / "d.h5"
    with writer_for(path, rec) as w:
        pos, kw = rows(rec, 0, 30)
        w.append(*pos, **kw)
        w.write_truth(**rec.truth)
        with pytest.raises(ValueError, match="already called"):
            w.write_truth(targets=rec.truth["targets"])
    assert_records_equal(rec, read_dataset(path))


def test_truth_row_count_mismatch_detected_at_close(tmp_path):
    rec = make_records(n=20)
    w = writer_for(tmp_path / "d.h5", rec)
    w.write_truth(tx_pos=rec.truth["tx_pos"][:10], rx_pos=rec.truth["rx_pos"][:10])
    pos, kw = rows(rec, 0, 20)
    w.append(*pos, **kw)
    with pytest.raises(ValueError, match="have 10 rows but 20 scans"):
        w.close()


def test_flags_bits_preserved(tmp_path):
    rec = make_records(n=256, raw=False, optional=False, truth=False)
    rec.flags = np.arange(256).astype(np.uint8)  # every bit pattern
    write_dataset(tmp_path / "d.h5", rec)
    back = read_dataset(tmp_path / "d.h5")
    np.testing.assert_array_equal(back.flags, np.arange(256, dtype=np.uint8))
    np.testing.assert_array_equal(fl.usable(back.flags), fl.usable(rec.flags))


def test_target_table_covers_every_target_field():
    assert set(TARGET_STR_COLUMNS) | set(TARGET_FLOAT_COLUMNS) == {f.name for f in dataclasses.fields(Target)}
    targets = make_scene().targets
    assert targets_from_table(targets_to_table(targets)) == targets
    assert targets_from_table(targets_to_table(())) == ()


def test_target_table_defaults_and_missing_columns():
    table = {"label": ["a"], "shape": ["sphere"], "x": [1.0], "y": [2.0], "depth": [0.1]}
    assert targets_from_table(table) == (Target(label="a", shape="sphere", x=1.0, y=2.0, depth=0.1),)
    with pytest.raises(DatasetFormatError, match="required column"):
        targets_from_table({"label": ["a"], "x": [1.0]})
    with pytest.raises(DatasetFormatError, match="different lengths"):
        targets_from_table({"label": ["a", "b"], "x": [1.0]})


def test_scene_json_round_trip_and_unknown_keys():
    scene = make_scene()
    assert scene_from_json(scene_to_json(scene)) == scene
    assert scene_from_dict(dataclasses.asdict(Scene())) == Scene()
    d = dataclasses.asdict(scene)
    d["weather"] = "rain"
    with pytest.raises(ValueError, match="does not match"):
        scene_from_dict(d)
    import json
    with pytest.warns(UserWarning, match="kept as a dict"):
        assert scene_from_json(json.dumps(d)) == json.loads(json.dumps(d))


# --------------------------------------------------------------------------- reader errors

def _write_small(path, **kw) -> ScanRecords:
    rec = make_records(n=12, ns=16, **kw)
    write_dataset(path, rec)
    return rec


def test_error_not_hdf5(tmp_path):
    p = tmp_path / "notes.h5"
    p.write_text("this is a text file, not HDF5\n")
    with pytest.raises(DatasetFormatError, match="is not a gprsar dataset"):
        read_dataset(p)


def test_error_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_dataset(tmp_path / "nope.h5")


def test_error_hdf5_without_format_attr(tmp_path):
    p = tmp_path / "other.h5"
    with h5py.File(p, "w") as f:
        f.create_dataset("x", data=np.arange(3))
    with pytest.raises(DatasetFormatError, match="is not a gprsar dataset.*'format' is missing"):
        read_dataset(p)
    with h5py.File(p, "a") as f:
        f.attrs["format"] = "something-else"
    with pytest.raises(DatasetFormatError, match="is not a gprsar dataset.*something-else"):
        read_dataset(p)


def test_error_newer_version_names_both_versions(tmp_path):
    p = tmp_path / "d.h5"
    _write_small(p)
    with h5py.File(p, "a") as f:
        f.attrs["version"] = np.int64(FORMAT_VERSION + 1)
    with pytest.raises(DatasetFormatError, match=rf"version {FORMAT_VERSION + 1}.*up to {FORMAT_VERSION}"):
        read_dataset(p)


def test_error_missing_scans_time(tmp_path):
    p = tmp_path / "d.h5"
    _write_small(p)
    with h5py.File(p, "a") as f:
        del f["scans/time"]
    with pytest.raises(DatasetFormatError, match="/scans/time is missing"):
        read_dataset(p)


def test_error_missing_radar_attr(tmp_path):
    p = tmp_path / "d.h5"
    _write_small(p)
    with h5py.File(p, "a") as f:
        del f["radar"].attrs["dt"]
    with pytest.raises(DatasetFormatError, match="/radar dt is missing"):
        read_dataset(p)


@pytest.mark.parametrize("name, data, match", [
    ("scans/time", np.zeros(12, dtype=np.float32), r"/scans/time has dtype float32, expected float64"),
    ("scans/flags", np.zeros(12, dtype=np.int32), r"/scans/flags has dtype int32, expected uint8"),
    ("scans/tx_pos", np.zeros((12, 2)), r"/scans/tx_pos has shape \[12, 2\], expected \[\*, 3\]"),
    ("radar/channels", np.zeros((12, 3), dtype=np.int16), r"/radar/channels has shape"),
    ("scans/samples", np.zeros(12, dtype=np.float32), r"/scans/samples has shape \[12\]"),
])
def test_error_wrong_dtype_or_shape(tmp_path, name, data, match):
    p = tmp_path / "d.h5"
    _write_small(p)
    with h5py.File(p, "a") as f:
        del f[name]
        f.create_dataset(name, data=data)
    with pytest.raises(DatasetFormatError, match=match):
        read_dataset(p)


def test_error_length_mismatch(tmp_path):
    p = tmp_path / "d.h5"
    _write_small(p)
    with h5py.File(p, "a") as f:
        del f["scans/height_agl"]
        f.create_dataset("scans/height_agl", data=np.zeros(11))
    with pytest.raises(DatasetFormatError, match="/scans/height_agl has 11 rows.*length mismatch"):
        read_dataset(p)


def test_error_truth_length_mismatch(tmp_path):
    p = tmp_path / "d.h5"
    _write_small(p)
    with h5py.File(p, "a") as f:
        del f["truth/rx_pos"]
        f.create_dataset("truth/rx_pos", data=np.zeros((13, 3)))
    with pytest.raises(DatasetFormatError, match="/truth/rx_pos has 13 rows"):
        read_dataset(p)


def test_error_channel_out_of_range(tmp_path):
    p = tmp_path / "d.h5"
    _write_small(p)
    with h5py.File(p, "a") as f:
        f["scans/channel"][3] = 12
    with pytest.raises(DatasetFormatError, match="/scans/channel"):
        read_dataset(p)


def test_rows_beyond_n_scans_complete_are_ignored_with_warning(tmp_path):
    p = tmp_path / "d.h5"
    rec = _write_small(p)
    with h5py.File(p, "a") as f:
        f.attrs["n_scans_complete"] = np.int64(9)
    with pytest.warns(IncompleteDatasetWarning, match="3 row"):
        back = read_dataset(p, with_truth=False)
    assert back.n_scans == 9
    np.testing.assert_array_equal(back.samples, rec.samples[:9])
    with h5py.File(p, "a") as f:
        f.attrs["n_scans_complete"] = np.int64(13)
    with pytest.raises(DatasetFormatError, match="n_scans_complete"):
        read_dataset(p)


def test_writer_killed_between_resizes_reads_complete_rows(tmp_path):
    """A writer killed while resizing the datasets of the next chunk leaves unequal lengths: still readable."""
    p = tmp_path / "d.h5"
    rec = _write_small(p)
    with h5py.File(p, "a") as f:
        f.attrs["writer_open"] = np.int8(1)
        f["scans/samples"].resize(20, axis=0)
        f["scans/time"].resize(16, axis=0)
    with pytest.warns(IncompleteDatasetWarning, match="8 row"):
        back = read_dataset(p)
    assert_records_equal(rec, back)  # truth tx_pos still has 12 rows: fine for a truncated file
    with h5py.File(p, "a") as f:
        f.attrs["writer_open"] = np.int8(0)
    with pytest.raises(DatasetFormatError, match="length mismatch"):
        read_dataset(p)


def test_file_appears_only_once_its_layout_is_complete(tmp_path):
    rec = make_records(n=10, raw=False, optional=False, truth=False)
    path = tmp_path / "d.h5"
    path.write_text("an old file that the writer replaces")
    w = writer_for(path, rec)
    assert not path.exists() and (tmp_path / "d.h5.creating").exists()
    with pytest.raises(FileNotFoundError):
        DatasetReader(path).poll()
    pos, _ = rows(rec, 0, 10)
    w.append(*pos)
    assert path.exists() and not (tmp_path / "d.h5.creating").exists()
    w.close()
    empty = tmp_path / "empty.h5"
    writer_for(empty, rec).close()  # a writer closed without rows still leaves a valid, empty dataset
    assert read_dataset(empty).n_scans == 0 and not (tmp_path / "empty.h5.creating").exists()


def test_file_without_counter_from_another_tool_reads_all_rows(tmp_path):
    """A converter that writes the core layout with plain h5py (no SWMR, no n_scans_complete) is accepted."""
    p = tmp_path / "ext.h5"
    n, ns = 5, 8
    with h5py.File(p, "w") as f:
        f.attrs["format"], f.attrs["version"] = "gprsar-dataset", 1
        r = f.create_group("radar")
        r.attrs.update({"dt": 1e-10, "t0": 0.0, "f_min": 0.5e9, "f_max": 2.5e9})
        r["channels"] = np.array([[0, 0]], dtype=np.int16)
        r["tx_offset_body"] = np.zeros((1, 3))
        r["rx_offset_body"] = np.array([[0.0, 0.1, 0.0]])
        s = f.create_group("scans")
        s["samples"] = np.ones((n, ns), dtype=">f4")  # big-endian is fine: kind and size match
        s["time"] = np.arange(n, dtype=np.float64)
        s["channel"] = np.zeros(n, dtype=np.int16)
        s["tx_pos"] = np.zeros((n, 3))
        s["rx_pos"] = np.zeros((n, 3))
        s["flags"] = np.zeros(n, dtype=np.uint8)
    back = read_dataset(p)
    assert back.n_scans == n and back.samples.dtype == np.float32 and back.truth is None
    np.testing.assert_array_equal(back.samples, np.ones((n, ns), dtype=np.float32))


# --------------------------------------------------------------------------- writer errors

def test_writer_rejects_bad_input(tmp_path):
    rec = make_records(n=10, raw=False, optional=False, truth=False)
    w = writer_for(tmp_path / "d.h5", rec)
    pos, kw = rows(rec, 0, 10)
    with pytest.raises(ValueError, match="unexpected field"):
        w.append(*pos, attitude=np.zeros((10, 4)))
    bad = list(pos)
    bad[0] = rec.samples[:, :5]
    with pytest.raises(ValueError, match=r"samples: expected shape \[10, 64\]"):
        w.append(*bad)
    bad = list(pos)
    bad[2] = np.full(10, 99)
    with pytest.raises(ValueError, match="channel: values must be rows"):
        w.append(*bad)
    bad = list(pos)
    bad[5] = np.full(10, 300)
    with pytest.raises(ValueError, match="flags: values outside the range of uint8"):
        w.append(*bad)
    bad = list(pos)
    bad[3] = np.full((10, 3), np.nan)
    with pytest.raises(ValueError, match="tx_pos must be finite"):
        w.append(*bad)
    bad = list(pos)
    bad[2] = np.full(10, 0.5)
    with pytest.raises(ValueError, match="channel: expected integers"):
        w.append(*bad)
    assert w.n_scans == 0
    w.append(*pos)
    w.close()
    with pytest.raises(ValueError, match="closed"):
        w.append(*pos)
    assert read_dataset(tmp_path / "d.h5").n_scans == 10


def test_writer_rejects_bad_header(tmp_path):
    geo = array_preset("single-1x2")
    base = dict(channels=geo.channels, tx_offset_body=geo.tx_offset_body, rx_offset_body=geo.rx_offset_body,
                dt=5e-11, t0=0.0, f_min=1e9, f_max=3e9, n_samples=32)
    cases = [({"dt": 0.0}, "dt must be"), ({"f_min": 3e9, "f_max": 1e9}, "f_min < f_max"),
             ({"channels": [[0, 5]]}, "tx/rx ids"), ({"optional": ("wind",)}, "unknown optional"),
             ({"raw_n_samples": 64, "raw_dt": 1e-10}, "needs mseq_code"),
             ({"raw_n_samples": 64, "raw_dt": 1e-10, "mseq_code": [1, 0, -1]}, r"\+1/-1"),
             ({"attrs": {"meta": {"a": 1}}}, "not storable"), ({"attrs": {"version": 3}}, "reserved"),
             ({"mseq_code": [1, -1]}, "without raw_n_samples")]
    for i, (over, match) in enumerate(cases):
        with pytest.raises(ValueError, match=match):
            DatasetWriter(tmp_path / f"d{i}.h5", **{**base, **over})


def test_writer_validates_optional_arrays(tmp_path):
    rec = make_records(n=10, raw=False, optional=True, truth=False)
    w = writer_for(tmp_path / "d.h5", rec)
    pos, kw = rows(rec, 0, 10)
    with pytest.raises(ValueError, match="unit quaternions"):
        w.append(*pos, **{**kw, "attitude": 2 * kw["attitude"]})
    with pytest.raises(ValueError, match="direction"):
        w.append(*pos, **{**kw, "direction": np.full(10, 2)})
    with pytest.raises(ValueError, match=r"missing field\(s\) \['sweep'\]"):
        w.append(*pos, **{k: v for k, v in kw.items() if k != "sweep"})
    w.close()


# --------------------------------------------------------------------------- live reader

def test_dataset_reader_follows_a_file_being_written(tmp_path):
    rec = make_records(n=40, raw=False, truth=False)
    path = tmp_path / "live.h5"
    w = writer_for(path, rec)
    reader = DatasetReader(path)
    pos, kw = rows(rec, 0, 15)
    w.append(*pos, **kw)
    got = reader.poll()
    assert got.n_scans == 15 and reader.writer_open
    assert reader.poll() is None
    pos, kw = rows(rec, 15, 40)
    w.append(*pos, **kw)
    got2 = reader.poll()
    np.testing.assert_array_equal(got2.samples, rec.samples[15:40])
    np.testing.assert_array_equal(got2.attitude, rec.attitude[15:40])
    w.close()
    assert reader.poll() is None and not reader.writer_open


def test_iter_chunks_in_a_thread_sees_every_row(tmp_path):
    rec = make_records(n=50, raw=False, optional=False, truth=False)
    path = tmp_path / "live.h5"
    got: list[ScanRecords] = []
    errors: list[BaseException] = []

    def consume() -> None:
        try:
            for chunk in iter_chunks(path, poll_s=0.01, idle_timeout_s=20.0):
                got.append(chunk)
        except BaseException as exc:  # reported below
            errors.append(exc)

    t = threading.Thread(target=consume)
    t.start()
    with writer_for(path, rec) as w:
        for a in range(0, 50, 10):
            pos, _ = rows(rec, a, a + 10)
            w.append(*pos)
    t.join(timeout=30)
    assert not t.is_alive() and not errors, errors
    np.testing.assert_array_equal(np.concatenate([c.samples for c in got]), rec.samples)
    np.testing.assert_array_equal(np.concatenate([c.time for c in got]), rec.time)


def test_iter_chunks_start_row_and_idle_timeout(tmp_path):
    rec = make_records(n=20, raw=False, optional=False, truth=False)
    path = tmp_path / "live.h5"
    w = writer_for(path, rec)
    pos, _ = rows(rec, 0, 20)
    w.append(*pos)
    it = iter_chunks(path, start_row=12, poll_s=0.01, idle_timeout_s=0.2)
    first = next(it)
    np.testing.assert_array_equal(first.samples, rec.samples[12:])
    with pytest.raises(TimeoutError, match="no new rows"):
        next(it)
    w.close()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert [c.n_scans for c in iter_chunks(path, poll_s=0.01, idle_timeout_s=1.0)] == [20]
