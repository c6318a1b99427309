"""PSCR (seed 000 eq. 8 / seed 001 eq. 4) on hand-built images with known target and clutter levels."""

import numpy as np
import pytest

from gprsar.image import Image3D
from gprsar.metrics.pscr import pscr_db, pscr_details
from gprsar.scene import Target


def image(nz=11):
    x = np.round(0.05 * np.arange(61), 6)  # 0 .. 3 m
    y = np.round(0.05 * np.arange(81), 6)  # 0 .. 4 m
    z = np.round(-0.01 * np.arange(nz), 6)
    return Image3D(x=x, y=y, z=z, data=np.zeros((x.size, y.size, z.size), np.complex64))


DISK = Target(label="disk", shape="disk", x=1.5, y=2.0, depth=0.05, diameter=0.2, height=0.02)


def test_known_ratio_in_db():
    img = image()
    k = img.slice_index(-0.05)
    X, Y = np.meshgrid(img.x, img.y, indexing="ij")
    in_clutter = (np.abs(X - 1.5) <= 0.5 + 1e-9) & (np.abs(Y - 2.0) <= 0.5 + 1e-9)
    in_target = (np.abs(X - 1.5) <= 0.1 + 1e-9) & (np.abs(Y - 2.0) <= 0.1 + 1e-9)
    # clutter alternates amplitude 1 and 3 (mean power 5), target pixels 10 with a peak of 40j
    checker = np.where((np.arange(61)[:, None] + np.arange(81)[None, :]) % 2 == 0, 1.0, 3.0)
    sl = np.where(in_clutter & ~in_target, checker, 0.0).astype(np.complex64)
    sl[in_target] = 10.0
    sl[30, 40] = 40j
    sl[~in_clutter] = 1000.0  # outside the 1 m x 1 m square: must be ignored
    img.data[:, :, k] = sl
    d = pscr_details(img, DISK)
    mean_clutter = np.mean(np.abs(sl[in_clutter & ~in_target].astype(np.complex128)) ** 2)
    assert 4.9 < mean_clutter < 5.1  # the checker averages to (1 + 9) / 2
    assert d["pscr_db"] == pytest.approx(10 * np.log10(1600 / mean_clutter), abs=1e-9)
    assert d["n_target"] == 25 and d["n_clutter"] == 21 * 21 - 25 and d["z_t"] == pytest.approx(-0.05)
    # the seed's A_c excludes A_t; including it raises the clutter mean
    incl = pscr_db(img, DISK, exclude_target=False)
    mean_incl = np.mean(np.abs(sl[in_clutter].astype(np.complex128)) ** 2)
    assert incl == pytest.approx(10 * np.log10(1600 / mean_incl), abs=1e-9)


def test_slice_choice_peak_depth_and_explicit():
    img = image()
    img.data[:, :, :] = 1.0
    img.data[30, 40, img.slice_index(-0.07)] = 10.0  # detected 2 cm deeper than the nominal top
    assert pscr_details(img, DISK)["z_t"] == pytest.approx(-0.07)  # default: peak within extent +- margin
    assert pscr_db(img, DISK) == pytest.approx(20.0, abs=1e-6)
    assert pscr_db(img, DISK, z_mode="depth") == pytest.approx(0.0, abs=1e-6)
    assert pscr_db(img, DISK, z_target=-0.07) == pytest.approx(20.0, abs=1e-6)


def test_tiny_target_uses_nearest_pixel_and_bad_input():
    img = image()
    img.data[:, :, :] = 1.0
    img.data[30, 40, 5] = 2.0
    tiny = Target(label="s", shape="sphere", x=1.51, y=2.01, depth=0.05, diameter=0.02)
    assert pscr_db(img, tiny, z_mode="depth") == pytest.approx(10 * np.log10(4.0), abs=1e-6)
    far = Target(label="far", shape="disk", x=50.0, y=50.0, depth=0.05, diameter=0.2)
    with pytest.raises(ValueError, match="no clutter pixels"):
        pscr_db(img, far)
    with pytest.raises(ValueError, match="z_mode"):
        pscr_db(img, DISK, z_mode="middle")
