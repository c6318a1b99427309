"""Serial link budget: the array's stream at 8N1 fits 921,600 baud and is refused at 115,200."""

from __future__ import annotations

import pytest

from hil.radar.frame_format import frame_size
from hil.radar.link_budget import (DEFAULT_BAUD, LinkBudgetError, check_link_budget, link_budget,
                                   recommended_baud)
from hil.radar.settings import RadarSettings, SampleFormat, settings_for_preset

pytestmark = pytest.mark.timeout(30)


def test_array_rates():
    s = settings_for_preset("array-3x4")
    b = link_budget(s)
    assert b.baud == DEFAULT_BAUD == 921_600
    assert b.frame_bytes == frame_size(512) == 1024 + 72  # 24 framing + 48 A-scan header
    # 12 x 512 x 2 B every 0.28 s at 10 bit per byte: 438.9 kbit/s of samples (the "about 440 kbit/s")
    assert b.payload_bit_rate == pytest.approx(12 * 512 * 2 * 10 / 0.28)
    assert 435e3 < b.payload_bit_rate < 445e3
    assert b.line_bit_rate == pytest.approx(12 * 1096 * 10 / 0.28)
    assert b.utilisation == pytest.approx(0.510, abs=1e-3)
    assert check_link_budget(s, 921_600) == b
    assert recommended_baud(s) == 921_600


@pytest.mark.parametrize("baud", [115_200, 230_400, 460_800])
def test_array_refused_on_slow_lines(baud):
    with pytest.raises(LinkBudgetError, match=rf"of {baud} baud.*use >= 921600 baud"):
        check_link_budget(settings_for_preset("array-3x4"), baud)


def test_margin_is_enforced():
    s = settings_for_preset("array-3x4")
    need = link_budget(s).line_bit_rate
    check_link_budget(s, int(need / 0.8) + 1)
    with pytest.raises(LinkBudgetError):
        check_link_budget(s, int(need / 0.8) - 1)  # carries it, but without the 20 % margin
    check_link_budget(s, int(need) + 1, max_utilisation=1.0)


def test_single_and_heavier_configurations():
    single = settings_for_preset("single-1x2")  # 2 channels every 25 ms: 877 kbit/s, 95 % of 921,600
    with pytest.raises(LinkBudgetError):
        check_link_budget(single)
    assert recommended_baud(single) == 1_500_000
    wide = RadarSettings(n_samples=1024, sample_format=SampleFormat.FLOAT32)
    with pytest.raises(LinkBudgetError, match="3000000"):
        check_link_budget(wide)  # 1.79 Mbit/s
    with pytest.raises(LinkBudgetError, match="no standard baud"):
        recommended_baud(RadarSettings(n_samples=8192, sample_format=SampleFormat.FLOAT32))
