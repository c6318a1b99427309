"""Seed 001 eq. 3 sampling criterion: values, argument checks, and that both callers use it."""

import math

import pytest

from gprsar.radar.sampling_criterion import sampling_interval
from gprsar.scene import C0

LAM = C0 / 3e9


def test_eq3_values():
    assert sampling_interval(f_max=3e9, aperture=2.0, height=1.5) / LAM == pytest.approx(math.sqrt(1 + 2.25) / 4)
    assert sampling_interval(f_max=3e9, aperture=1.0, height=1.5) / LAM == pytest.approx(math.sqrt(0.25 + 2.25) / 2)
    assert sampling_interval(f_max=3e9, aperture=2.0, height=1.5) / LAM == pytest.approx(0.45, abs=0.005)
    assert sampling_interval(f_max=3e9, aperture=1.0, height=0.0) == pytest.approx(LAM / 4)  # h = 0: lambda/4


def test_arguments_are_keyword_only():
    with pytest.raises(TypeError):
        sampling_interval(3e9, 2.0, 1.5)


@pytest.mark.parametrize("kw", [dict(f_max=0.0), dict(f_max=float("nan")), dict(aperture=0.0), dict(height=-0.1)])
def test_rejects_bad_arguments(kw):
    with pytest.raises(ValueError, match="need"):
        sampling_interval(**(dict(f_max=3e9, aperture=2.0, height=1.5) | kw))


def test_coverage_cells_and_chain_spacing_use_it():
    from gprsar.chain.pipeline import ChainConfig, default_spacing
    from sim.coverage import cell_sizes

    along, across = cell_sizes("criterion", f_max=2.5e9, height=1.2, mask_along=2.0, mask_across=1.0)
    assert along == sampling_interval(f_max=2.5e9, aperture=2.0, height=1.2)
    assert across == sampling_interval(f_max=2.5e9, aperture=1.0, height=1.2)
    cfg = ChainConfig(band=(1e9, 2.5e9), mask_along=2.0, dxy=1.0, subsample_spacing=None)  # None: the criterion
    assert default_spacing(None, cfg, 1.2) == along
