"""image.h5 (gprsar/IMAGE.md): every field round-trips; bad files give ImageFormatError, never a crash."""

import dataclasses

import h5py
import numpy as np
import pytest

from gprsar.chain.pipeline import ChainConfig
from gprsar.image import Image3D
from gprsar.io.image import (IMAGE_FORMAT, IMAGE_FORMAT_VERSION, ImageFormatError, read_chain_config, read_image,
                             read_images, write_image)


def _images():
    rng = np.random.default_rng(0)
    x, y, z = np.arange(5) * 0.05, 1.0 + np.arange(7) * 0.05, -0.01 * np.arange(4)[::-1]
    data = (rng.normal(size=(5, 7, 4)) + 1j * rng.normal(size=(5, 7, 4))).astype(np.complex64)
    mask = rng.random((5, 7)) > 0.3
    psm = Image3D(x, y, z, data, mask, {"method": "psm"})
    sar = Image3D(x, y, z, rng.random((5, 7, 4)).astype(np.float32), None, {"method": "masked-sar"})
    return psm, sar


def test_every_field_round_trips(tmp_path):
    psm, sar = _images()
    cfg = ChainConfig(method="both", dxy=0.05, area=(0.0, 0.2, 1.0, 1.3), band=(1e9, 3e9), eps_r=5.5)
    p = write_image(tmp_path / "image.h5", {"psm": psm, "masked-sar": sar}, "psm",
                    chain_config=dataclasses.asdict(cfg), attrs={"h_ref": 1.5, "dataset": "d.h5", "note": None})
    back = read_image(p)
    for a in ("x", "y", "z"):
        assert np.array_equal(getattr(back, a), getattr(psm, a)) and getattr(back, a).dtype == np.float64
    assert back.data.dtype == np.float32 and np.array_equal(back.data, np.abs(psm.data).astype(np.float32))
    assert back.mask.dtype == bool and np.array_equal(back.mask, psm.mask)
    assert back.meta["method"] == "psm" and back.meta["primary_method"] == "psm"
    assert back.meta["h_ref"] == 1.5 and back.meta["dataset"] == "d.h5" and back.meta["note"] == "none"
    assert back.meta["format"] == IMAGE_FORMAT and back.meta["version"] == IMAGE_FORMAT_VERSION
    other = read_image(p, "masked-sar")
    assert np.array_equal(other.data, sar.data) and other.mask is None and other.meta["method"] == "masked-sar"
    both = read_images(p)
    assert list(both) == ["psm", "masked-sar"] and np.array_equal(both["psm"].mask, psm.mask)
    assert ChainConfig(**read_chain_config(p)) == cfg  # tuples and floats come back exactly


def test_write_refuses_inconsistent_images(tmp_path):
    psm, sar = _images()
    with pytest.raises(ValueError, match="primary image 'psm' is not among"):
        write_image(tmp_path / "a.h5", {"masked-sar": sar}, "psm")
    shifted = dataclasses.replace(sar, x=sar.x + 0.01)
    with pytest.raises(ValueError, match="not on the grid"):
        write_image(tmp_path / "a.h5", {"psm": psm, "masked-sar": shifted}, "psm")


def _corrupt(path, edit):
    psm, _ = _images()
    write_image(path, {"psm": psm}, "psm")
    with h5py.File(path, "a") as f:
        edit(f)
    return path


@pytest.mark.parametrize("edit, message", [
    (lambda f: f.attrs.__setitem__("format", "something-else"), "format 'something-else'"),
    (lambda f: f.attrs.__setitem__("version", IMAGE_FORMAT_VERSION + 1), "version 2"),
    (lambda f: f.__delitem__("y"), "axis 'y' missing"),
    (lambda f: f.__delitem__("magnitude"), "magnitude missing"),
    (lambda f: (f.__delitem__("z"), f.__setitem__("z", np.zeros(9))), "magnitude has shape"),
    (lambda f: (f.__delitem__("support"), f.__setitem__("support", np.ones((2, 2), np.uint8))),
     "support has shape"),
])
def test_malformed_files_are_clear_errors(tmp_path, edit, message):
    p = _corrupt(tmp_path / "bad.h5", edit)
    with pytest.raises(ImageFormatError, match=message):
        read_image(p)


def test_missing_non_hdf5_and_unknown_method(tmp_path):
    with pytest.raises(ImageFormatError, match="not found"):
        read_image(tmp_path / "nope.h5")
    (tmp_path / "text.h5").write_text("not hdf5")
    with pytest.raises(ImageFormatError, match="not a readable HDF5"):
        read_image(tmp_path / "text.h5")
    psm, _ = _images()
    p = write_image(tmp_path / "one.h5", {"psm": psm}, "psm")
    with pytest.raises(ImageFormatError, match="no 'masked-sar' image"):
        read_image(p, "masked-sar")
    with pytest.raises(ImageFormatError, match="no recorded chain configuration"):
        read_chain_config(p)
