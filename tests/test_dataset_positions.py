"""read_scan_positions and read_truth: parts of a dataset without the A-scans, validated like the full reader."""

import h5py
import numpy as np
import pytest
from test_dataset import make_records

from gprsar.io.dataset import DatasetFormatError, read_dataset, read_scan_positions, write_dataset


def test_positions_equal_the_full_reader(tmp_path):
    p = tmp_path / "d.h5"
    write_dataset(p, make_records(), chunk_rows=8)
    full, pos = read_dataset(p), read_scan_positions(p)
    for k in ("tx_pos", "rx_pos", "flags", "channel", "sweep"):
        assert np.array_equal(getattr(pos, k), getattr(full, k)) and getattr(pos, k).dtype == getattr(full, k).dtype
    assert pos.attrs == full.attrs


def test_incomplete_rows_left_out_and_bad_files_refused(tmp_path):
    p = tmp_path / "d.h5"
    rec = make_records(optional=False)
    write_dataset(p, rec)
    with h5py.File(p, "a") as f:
        f.attrs["n_scans_complete"] = np.int64(rec.n_scans - 2)
    pos = read_scan_positions(p)
    assert pos.tx_pos.shape[0] == rec.n_scans - 2 and pos.sweep is None
    with h5py.File(p, "a") as f:
        del f["scans/rx_pos"]
    with pytest.raises(DatasetFormatError, match="rx_pos"):
        read_scan_positions(p)
    (tmp_path / "x.h5").write_text("no")
    with pytest.raises(DatasetFormatError, match="not an HDF5"):
        read_scan_positions(tmp_path / "x.h5")


def test_truth_alone_equals_the_full_readers(tmp_path):
    from gprsar.io.dataset import read_truth

    p = tmp_path / "d.h5"
    write_dataset(p, make_records(), chunk_rows=8)
    full, truth = read_dataset(p).truth, read_truth(p)
    assert truth["targets"] == full["targets"] and truth["scene"] == full["scene"]
    assert np.array_equal(truth["tx_pos"], full["tx_pos"])
    write_dataset(tmp_path / "bare.h5", make_records(truth=False))
    assert read_truth(tmp_path / "bare.h5") is None
