"""gprsar.io.dataset on damaged files: truncation, flipped bytes in chunks and in metadata, Fletcher-32 checksums."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import threading
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest

from gprsar.io import flags as fl
from gprsar.io.dataset import (
    DamagedDatasetWarning,
    DatasetDamagedError,
    DatasetFormatError,
    DatasetReader,
    DatasetTruncatedError,
    _lookup3,
    _read_superblock,
    iter_chunks,
    read_dataset,
    read_scan_positions,
    read_truth,
    write_dataset,
)

sys.path.insert(0, str(Path(__file__).parent))
from test_dataset import assert_records_equal, make_records, rows, writer_for  # noqa: E402

HELPER = Path(__file__).with_name("helpers_dataset_writer.py")
CHUNK = 32  # rows per HDF5 chunk in these files
N = 300  # rows: 9 full chunks and a partial one

pytestmark = pytest.mark.timeout(60)  # every damaged file must give its answer in seconds, never hang


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    """A dataset written by the current writer (every field, truth) and the records it holds."""
    rec = make_records(n=N, ns=64, seed=3)
    path = tmp_path_factory.mktemp("orig") / "d.h5"
    write_dataset(path, rec, chunk_rows=CHUNK)
    return path, rec


def _copy(src: Path, dst: Path) -> Path:
    dst.write_bytes(src.read_bytes())
    return dst


def _flip(path: Path, offsets, mask: int = 0xFF) -> None:
    """XOR the bytes at `offsets` of `path` with `mask`."""
    with path.open("r+b") as fh:
        for o in offsets:
            fh.seek(int(o))
            b = fh.read(1)
            fh.seek(int(o))
            fh.write(bytes([b[0] ^ mask]))


def _chunk(path: Path, name: str, row: int) -> tuple[int, int]:
    """(byte offset, size) of the chunk of /scans/{name} holding `row`."""
    with h5py.File(path, "r") as f:
        ds = f[f"scans/{name}"]
        info = ds.id.get_chunk_info_by_coord((row // CHUNK * CHUNK,) + (0,) * (ds.ndim - 1))
        return info.byte_offset, info.size


def _mark_writer_open(path: Path) -> None:
    """Set the v3 superblock's 'open for SWMR writing' flags (as a killed writer leaves them), checksum updated."""
    with path.open("r+b") as fh:
        head = bytearray(fh.read(48))
        assert head[8] == 3 and head[9] == 8
        head[11] = 0b101
        head[44:48] = _lookup3(bytes(head[:44])).to_bytes(4, "little")
        fh.seek(0)
        fh.write(head)


def _signatures(path: Path, sig: bytes) -> list[int]:
    """Offsets of every occurrence of an HDF5 metadata signature (e.g. b'OHDR') in the file."""
    data = path.read_bytes()
    out, i = [], data.find(sig)
    while i >= 0:
        out.append(i)
        i = data.find(sig, i + 1)
    return out


# ------------------------------------------------------------------ checksums are written; undamaged = identical

@pytest.mark.parametrize("compression", [None, "gzip", "lzf"])
def test_new_files_carry_fletcher32_on_every_dataset_and_read_back_identical(tmp_path, compression):
    rec = make_records(n=N, ns=64, seed=4)
    p = tmp_path / "d.h5"
    write_dataset(p, rec, chunk_rows=CHUNK, compression=compression)
    with h5py.File(p, "r") as f:
        names: list[str] = []
        f.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset) else None)
        assert {"scans/samples", "scans/tx_pos", "radar/channels", "truth/tx_pos", "truth/targets/label",
                "truth/flight/t"} <= set(names)
        assert all(f[n].fletcher32 for n in names), [n for n in names if not f[n].fletcher32]
        assert f["scans/samples"].compression == compression
        # the scene JSON sits in the (checksummed) object header, not in the unchecksummed global heap
        assert h5py.check_string_dtype(f["truth"].attrs.get_id("scene").dtype).length is not None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        back = read_dataset(p)
    assert_records_equal(rec, back)


def test_files_without_checksums_from_before_still_read(tmp_path):
    """Version 1 files written before the checksums (vlen strings, no filters) read as they always did."""
    rec = make_records(n=40, ns=16, raw=False, seed=5)
    p = tmp_path / "old.h5"
    with h5py.File(p, "w", libver=("v110", "v110")) as f:
        f.attrs.update({"format": "gprsar-dataset", "version": np.int64(1), "n_scans_complete": np.int64(40),
                        "writer_open": np.int8(0), **rec.attrs})
        r = f.create_group("radar")
        r.attrs.update({"dt": rec.dt, "t0": rec.t0, "f_min": rec.f_min, "f_max": rec.f_max})
        for k in ("channels", "tx_offset_body", "rx_offset_body"):
            r[k] = getattr(rec, k)
        s = f.create_group("scans")
        for k in ("samples", "time", "channel", "tx_pos", "rx_pos", "flags", "attitude", "height_agl", "sweep",
                  "direction"):
            v = getattr(rec, k)
            s.create_dataset(k, data=v, maxshape=(None, *v.shape[1:]), chunks=(16, *v.shape[1:]))
        g = f.create_group("truth")
        g["tx_pos"], g["rx_pos"] = rec.truth["tx_pos"], rec.truth["rx_pos"]
        from gprsar.io.dataset import scene_to_json, targets_to_table
        g.attrs["scene"] = scene_to_json(rec.truth["scene"])  # vlen string, as before
        tg = g.create_group("targets")
        for k, col in targets_to_table(rec.truth["targets"]).items():
            tg.create_dataset(k, data=col, dtype=h5py.string_dtype() if col.dtype == object else None)
        fg = g.create_group("flight")
        for k, v in rec.truth["flight"].items():
            fg[k] = v
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        back = read_dataset(p)
    assert_records_equal(rec, back)


def test_superblock_reader_agrees_with_hdf5(tmp_path):
    assert (_lookup3(b""), _lookup3(b"Four score and seven years ago")) == (0xDEADBEEF, 0x17770551)
    for kw in ({"libver": ("v110", "v110")}, {}, {"libver": ("v110", "v110"), "userblock_size": 1024}):
        p = tmp_path / "x.h5"
        with h5py.File(p, "w", **kw) as f:
            f["x"] = np.arange(1000.0)
        st = _read_superblock(p)  # checks the v2/v3 checksum
        assert st.eof == p.stat().st_size and not st.truncated and st.writer_flags == 0


# --------------------------------------------------------------------------- truncated files

@pytest.mark.parametrize("cut", ["empty", "in-signature", "in-superblock", "in-header", "quarter", "middle",
                                 "just-before-end"])
@pytest.mark.parametrize("writer", ["closed", "killed"])
def test_truncated_file_gives_complete_rows_or_a_clear_error(tmp_path, original, cut, writer):
    path, rec = original
    p = _copy(path, tmp_path / "cut.h5")
    if writer == "killed":
        _mark_writer_open(p)  # read as a SWMR reader: HDF5's retries must not turn into a hang
    size = p.stat().st_size
    at = {"empty": 0, "in-signature": 5, "in-superblock": 30, "in-header": 1500, "quarter": size // 4,
          "middle": size // 2, "just-before-end": size - 1}[cut]
    os.truncate(p, at)
    for read in (read_dataset, read_truth, read_scan_positions, lambda q: DatasetReader(q).poll()):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                got = read(p)
            except DatasetFormatError as exc:
                msg = str(exc)
                assert str(p) in msg and ("truncated" in msg or "cut short" in msg), msg
                continue
        # read as far as the complete chunks go: a prefix of the original rows, identical, with a warning
        assert any(issubclass(w.category, DamagedDatasetWarning) for w in caught)
        if read is read_dataset:
            n = got.n_scans
            assert n < N or cut == "just-before-end"
            np.testing.assert_array_equal(got.samples, rec.samples[:n])
            np.testing.assert_array_equal(got.tx_pos, rec.tx_pos[:n])


@pytest.mark.filterwarnings("ignore::gprsar.io.dataset.IncompleteDatasetWarning")  # the chunk the disk cut short
def test_disk_full_while_writing_keeps_every_reported_chunk(tmp_path):
    """A writer whose disk fills up (writes fail with EFBIG) leaves a short file: its complete chunks read back."""
    resource = pytest.importorskip("resource")
    path = tmp_path / "full.h5"
    rows_per_chunk, ns = 64, 128
    code = textwrap.dedent(f"""
        import resource, runpy, signal, sys
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG, like ENOSPC
        resource.setrlimit(resource.RLIMIT_FSIZE, (400_000, resource.RLIM_INFINITY))
        sys.argv = ["w", {str(path)!r}, "{rows_per_chunk}", "{ns}", "40"]  # ~35 kB a chunk: fails near chunk 8
        runpy.run_path({str(HELPER)!r}, run_name="__main__")
    """)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HELPER.parent.parent), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    reported = sum(1 for line in proc.stdout.splitlines() if line.endswith(" done"))
    assert proc.returncode != 0 and reported >= 2, (proc.returncode, proc.stdout, proc.stderr[-2000:])
    assert resource and _read_superblock(path).truncated  # the last flush got its superblock out, not its data
    with pytest.warns(DamagedDatasetWarning, match="is truncated"):
        back = read_dataset(path, with_truth=False)
    from helpers_dataset_writer import chunk_arrays
    assert back.n_scans >= reported * rows_per_chunk
    want = [chunk_arrays(k, rows_per_chunk, ns) for k in range(back.n_scans // rows_per_chunk)]
    np.testing.assert_array_equal(back.samples, np.concatenate([w["samples"] for w in want]))
    np.testing.assert_array_equal(back.time, np.concatenate([w["time"] for w in want]))


@pytest.mark.parametrize("writer", ["closed", "killed"])
def test_live_follower_does_not_hang_on_a_truncated_file(tmp_path, original, writer):
    path, _ = original
    p = _copy(path, tmp_path / "cut.h5")
    if writer == "killed":
        _mark_writer_open(p)
    os.truncate(p, p.stat().st_size // 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DamagedDatasetWarning)
        try:
            got = list(iter_chunks(p, poll_s=0.01, idle_timeout_s=30.0))  # returns or raises: never the timeout
        except DatasetTruncatedError as exc:
            assert "truncated" in str(exc)
        else:
            assert sum(c.n_scans for c in got) < N


# --------------------------------------------------------------------------- flipped bytes in the data

@pytest.mark.parametrize("compression", [None, "gzip"])
@pytest.mark.parametrize("writer", ["closed", "killed"])
def test_flipped_bytes_in_one_samples_chunk_flag_its_rows_only(tmp_path, compression, writer):
    rec = make_records(n=N, ns=64, seed=6)
    p = tmp_path / "d.h5"
    write_dataset(p, rec, chunk_rows=CHUNK, compression=compression)
    off, size = _chunk(p, "samples", 100)  # rows 96-127
    _flip(p, off + np.random.default_rng(0).choice(size, min(200, size), replace=False))
    if writer == "killed":
        _mark_writer_open(p)
    with pytest.warns(DamagedDatasetWarning, match=r"/scans/samples rows 96-127") as caught:
        back = read_dataset(p)
    assert [w.message.damage for w in caught if issubclass(w.category, DamagedDatasetWarning)] == \
        [[("samples", 96, 128, "rows kept, flagged CORRUPT_FRAME, samples NaN")]]
    bad = np.zeros(N, bool)
    bad[96:128] = True
    assert back.n_scans == N and np.isnan(back.samples[bad]).all()
    assert np.all(back.flags[bad] & fl.CORRUPT_FRAME) and not fl.usable(back.flags[bad]).any()
    np.testing.assert_array_equal(back.samples[~bad], rec.samples[~bad])
    np.testing.assert_array_equal(back.flags[~bad], rec.flags[~bad])
    np.testing.assert_array_equal(back.flags[bad] & ~np.uint8(fl.CORRUPT_FRAME),
                                  rec.flags[bad] & ~np.uint8(fl.CORRUPT_FRAME))
    for k in ("time", "tx_pos", "rx_pos", "raw_samples", "attitude", "sweep"):
        np.testing.assert_array_equal(getattr(back, k), getattr(rec, k), err_msg=k)


def test_flipped_bytes_in_a_position_chunk_leave_its_rows_out(tmp_path, original):
    path, rec = original
    p = _copy(path, tmp_path / "d.h5")
    off, size = _chunk(p, "tx_pos", 290)  # the last, partial chunk: rows 288-299
    _flip(p, [off + 7, off + size // 2])
    with pytest.warns(DamagedDatasetWarning, match=r"/scans/tx_pos rows 288-299 \(rows left out\)"):
        back = read_dataset(p)
    keep = np.arange(N) < 288
    assert back.n_scans == 288
    for k in ("samples", "time", "tx_pos", "rx_pos", "flags", "raw_samples", "height_agl"):
        np.testing.assert_array_equal(getattr(back, k), getattr(rec, k)[keep], err_msg=k)
    np.testing.assert_array_equal(back.truth["tx_pos"], rec.truth["tx_pos"][keep])  # truth rows stay aligned
    with pytest.warns(DamagedDatasetWarning, match="tx_pos rows 288-299"):
        pos = read_scan_positions(p)
    np.testing.assert_array_equal(pos.rx_pos, rec.rx_pos[keep])


def test_live_reader_reports_a_bad_chunk_and_goes_on(tmp_path, original):
    path, rec = original
    p = _copy(path, tmp_path / "d.h5")
    off, size = _chunk(p, "time", 40)  # rows 32-63
    _flip(p, [off + size // 3])
    reader = DatasetReader(p, start_row=20)
    with pytest.warns(DamagedDatasetWarning, match="/scans/time rows 32-63"):
        got = reader.poll()
    assert reader.next_row == N and got.n_scans == N - 20 - 32 and not reader.writer_open
    np.testing.assert_array_equal(got.time, np.concatenate([rec.time[20:32], rec.time[64:]]))


def test_corrupt_truth_is_left_out_with_a_warning(tmp_path, original):
    path, rec = original
    p = _copy(path, tmp_path / "d.h5")
    with h5py.File(p, "r") as f:
        info = f["truth/tx_pos"].id.get_chunk_info(0)
    _flip(p, [info.byte_offset + 3])
    with pytest.warns(DamagedDatasetWarning, match=r"/truth left out.*/truth"):
        back = read_dataset(p)
    assert back.truth is None and back.n_scans == N
    np.testing.assert_array_equal(back.samples, rec.samples)
    # a scene attribute that no longer parses (an old file's unchecksummed vlen string) is damage, not a crash
    with h5py.File(p, "a") as f:
        del f["truth/tx_pos"]
        f["truth"].attrs["scene"] = '{"layers": [{"eps_r": 4.5,'
    with pytest.warns(DamagedDatasetWarning, match="scene is not valid JSON"):
        assert read_truth(p) is None


def test_live_follower_with_checksums_sees_every_row_of_unaligned_appends(tmp_path):
    """A partly filled chunk is rewritten by each append; the reader's checksums must not flag it as corrupt."""
    rec = make_records(n=200, ns=64, raw=False, optional=False, truth=False, seed=8)
    path = tmp_path / "live.h5"
    got: list = []
    errors: list[BaseException] = []

    def consume() -> None:
        try:
            got.extend(iter_chunks(path, poll_s=0.001, idle_timeout_s=20.0))
        except BaseException as exc:  # reported below
            errors.append(exc)

    t = threading.Thread(target=consume)
    t.start()
    with writer_for(path, rec, chunk_rows=16, compression="gzip") as w:
        for a in range(0, 200, 7):
            pos, _ = rows(rec, a, min(a + 7, 200))
            w.append(*pos)
    t.join(timeout=40)
    assert not t.is_alive() and not errors, errors
    np.testing.assert_array_equal(np.concatenate([c.samples for c in got]), rec.samples)
    np.testing.assert_array_equal(np.concatenate([c.flags for c in got]), rec.flags)  # nothing flagged corrupt


# --------------------------------------------------------------------------- flipped bytes in the metadata

@pytest.mark.parametrize("writer", ["closed", "killed"])
def test_flipped_bytes_in_metadata_give_a_clear_error(tmp_path, original, writer):
    path, rec = original
    spots = {"superblock": [20]}
    for sig in (b"OHDR", b"OCHK", b"EAHD", b"EAIB", b"EADB", b"FRHP", b"FHDB", b"BTHD", b"BTLF", b"GCOL"):
        found = _signatures(path, sig)
        if writer == "killed":  # each failed block costs a SWMR reader its bounded retries (~0.3 s): one per kind
            found = found[:1]
        spots.update({f"{sig.decode()}@{o}": [o + 6, o + 9] for o in found})
    assert len(spots) > (8 if writer == "killed" else 20)
    outcomes: dict[str, str] = {}
    for name, offsets in spots.items():
        p = _copy(path, tmp_path / "m.h5")
        _flip(p, offsets, 0x5A)
        if writer == "killed" and name != "superblock":
            _mark_writer_open(p)
        with warnings.catch_warnings(record=True):
            warnings.simplefilter("always")
            try:
                back = read_dataset(p)
            except DatasetFormatError as exc:  # DatasetDamagedError, or a check of the layout that now fails
                assert str(p) in str(exc)
                outcomes[name] = type(exc).__name__
                continue
        # whatever was read is the original: damage never reaches the data silently (rows may be flagged)
        assert back.n_scans == N, name
        clean = (back.flags & fl.CORRUPT_FRAME) == (rec.flags & fl.CORRUPT_FRAME)
        np.testing.assert_array_equal(back.samples[clean], rec.samples[clean], err_msg=name)
        np.testing.assert_array_equal(back.tx_pos, rec.tx_pos, err_msg=name)
        outcomes[name] = "read"
    assert outcomes["superblock"] == "DatasetDamagedError"
    assert sum(v == "DatasetDamagedError" for v in outcomes.values()) >= len(spots) // 3, outcomes


def test_flipped_bytes_in_the_samples_header_or_index_are_refused(tmp_path, original):
    path, _ = original
    # the extensible-array blocks indexing /scans/samples hold its chunk addresses; flip the one that does
    hit = 0
    for o in _signatures(path, b"EAHD") + _signatures(path, b"EAIB") + _signatures(path, b"EADB"):
        p = _copy(path, tmp_path / "i.h5")
        _flip(p, [o + 6])
        with h5py.File(p, "r") as f:
            try:
                f["scans/samples"].id.get_chunk_info(0)
                continue  # this block indexes another dataset
            except (OSError, RuntimeError):
                pass
        hit += 1
        with pytest.raises(DatasetDamagedError, match=r"is damaged: HDF5 cannot read /scans/samples"):
            read_dataset(p)
    assert hit >= 1


# --------------------------------------------------------------------------- what the process CLI says

def test_process_cli_refuses_a_truncated_file_in_one_line(tmp_path, original, capsys):
    from scenarios.process import main

    path, _ = original
    p = _copy(path, tmp_path / "cut.h5")
    os.truncate(p, p.stat().st_size // 3)
    assert main(["--dataset", str(p), "--out", str(tmp_path / "out"), "--no-figures"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: {p} is truncated: ") and len(err.splitlines()) == 1


def test_process_never_images_a_corrupt_chunk(tmp_path):
    from helpers_chain_synth import two_channel_flight

    from gprsar.process_dataset import process_dataset
    from gprsar.scene import Scene, SoilLayer, Target

    tgt = Target(label="disk", shape="disk", x=0.72, y=1.23, depth=0.15, diameter=0.02, height=0.0)
    rec = two_channel_flight([(tgt.x, tgt.y, -tgt.depth, 1.0)], seed=5)
    rec.truth = {"targets": (tgt,), "scene": Scene(layers=(SoilLayer(eps_r=4.0),), targets=(tgt,))}
    p = tmp_path / "d.h5"
    write_dataset(p, rec, chunk_rows=256)
    clean = process_dataset(p, tmp_path / "clean", chain={"method": "psm"})
    with h5py.File(p, "r") as f:
        info = f["scans/samples"].id.get_chunk_info_by_coord((1024, 0))
    _flip(p, info.byte_offset + np.arange(0, info.size, info.size // 200))
    with pytest.warns(DamagedDatasetWarning, match="/scans/samples rows 1024-1279"):
        s = process_dataset(p, tmp_path / "damaged", chain={"method": "psm"})
    n_bad = int(np.count_nonzero(fl.usable(rec.flags[1024:1280])))
    assert s["counts"]["n_dropped_flags"] == clean["counts"]["n_dropped_flags"] + n_bad
    assert s["metrics"]["pd"] == 1.0
