"""CA-CFAR: design false-alarm rate on complex Gaussian noise; a bright scatterer is detected."""

import numpy as np
import pytest

from gprsar.image import Image3D
from gprsar.detect.cfar import cfar_alpha, cfar_detect, cfar_statistic


def noise_image(shape=(200, 200, 8), seed=0, mask=None) -> Image3D:
    rng = np.random.default_rng(seed)
    data = (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)).astype(np.complex64)
    return Image3D(x=0.05 * np.arange(shape[0]), y=0.05 * np.arange(shape[1]), z=-0.01 * np.arange(shape[2]),
                   data=data, mask=mask)


def test_alpha_closed_form():
    # N = 1: Pfa = 1 / (1 + alpha); large N tends to the known-noise threshold -ln(Pfa)
    assert cfar_alpha(0.1, 1) == pytest.approx(9.0)
    assert cfar_alpha(1e-3, 10**7) == pytest.approx(-np.log(1e-3), rel=1e-5)
    with pytest.raises(ValueError, match="pfa"):
        cfar_alpha(1.5, 10)


@pytest.mark.parametrize("pfa", [1e-2, 1e-3])
@pytest.mark.parametrize("guard,train", [(1, 2), (2, 4)])
def test_false_alarm_rate_on_noise_matches_design(pfa, guard, train):
    hits = cfar_detect(noise_image(), pfa, guard, train)
    rate = hits.mean()
    assert pfa / 2 < rate < 2 * pfa, rate


def test_edges_and_unsupported_pixels_keep_the_rate():
    mask = np.zeros((200, 200), dtype=bool)
    mask[20:180, 30:150] = True
    img = noise_image(mask=mask, seed=1)
    img.data[~mask] = 100.0  # unsupported pixels must neither be tested nor train
    hits = cfar_detect(img, 1e-2, 2, 3)
    assert not hits[~mask].any()
    rate = hits[mask].mean()
    assert 0.5e-2 < rate < 2e-2, rate
    _, n = cfar_statistic(img, 2, 3)
    assert n[100, 100, 0] == 11**2 - 5**2 and n[20, 30, 0] == 6 * 6 - 3 * 3


def test_bright_scatterer_is_detected():
    img = noise_image(shape=(60, 60, 3), seed=2)
    img.data[30, 31, 1] = 30.0  # power 900 vs noise power 2
    hits = cfar_detect(img, 1e-3, 2, 4)
    assert hits[30, 31, 1]


def test_bad_windows_rejected():
    with pytest.raises(ValueError, match="train"):
        cfar_detect(noise_image(shape=(10, 10, 1)), 1e-2, 1, 0)
    with pytest.raises(ValueError, match="integers"):
        cfar_detect(noise_image(shape=(10, 10, 1)), 1e-2, 1.5, 2)
