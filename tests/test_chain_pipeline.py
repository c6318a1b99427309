"""End-to-end chain on a synthetic two-channel boustrophedon flight: the buried point focuses where it is, the
bookkeeping is reported, bad input is refused; live (per-sweep) imaging ends with the batch image."""

import numpy as np
import pytest
from helpers_chain_synth import two_channel_flight

from gprsar.chain.live import LiveImager
from gprsar.chain.pipeline import ChainConfig, run_chain
from gprsar.io import flags as fl

TARGET = (0.72, 1.23, -0.15, 1.0)


@pytest.fixture(scope="module")
def flight():
    return two_channel_flight([TARGET], seed=4)


def peak_xyz(img):
    a = np.abs(img.data)
    i = np.unravel_index(np.argmax(a), a.shape)
    return np.array([img.x[i[0]], img.y[i[1]], img.z[i[2]]])


@pytest.mark.parametrize("coreg", [True, False])
def test_chain_focuses_buried_point(flight, coreg):
    seen: list[str] = []
    res = run_chain(flight, ChainConfig(eps_r=4.0, coreg=coreg), progress=lambda name, sec: seen.append(name))
    img = res.images["psm"]
    err = np.abs(peak_xyz(img) - np.array(TARGET[:3]))
    assert err[0] <= 0.05 and err[1] <= 0.05 and err[2] <= 0.01 + 1e-9
    assert img.data.shape == (img.x.size, img.y.size, img.z.size) and img.data.dtype == np.complex64
    assert res.counts["n_selected"] < flight.n_scans and res.counts["n_dropped_oversampled"] > 0
    assert res.counts["height_corrected"] > 0.9 * res.counts["n_selected"]
    assert set(res.timings) >= {"subsampling", "svd_filter", "height_shift", "interpolation", "psm"}
    assert set(seen) == set(res.timings) == set(res.peak_mb)  # progress per stage; traced peaks (trace_memory)
    assert min(res.peak_mb.values()) >= 0.0 and min(res.timings.values()) >= 0.0
    assert ("psm" in res.coreg_shift) == coreg
    # the surface echo is gone: the strongest response near z = 0 is far below the target peak
    k0 = img.slice_index(0.0)
    assert np.abs(img.data[:, :, k0]).max() < 0.3 * np.abs(img.data).max()


def test_flagged_scans_are_dropped_and_counted(flight):
    rec = flight.select(np.arange(flight.n_scans))
    rec.flags = rec.flags.copy()
    rec.flags[::10] = fl.CORRUPT_FRAME
    res = run_chain(rec, ChainConfig(eps_r=4.0))
    assert res.counts["n_dropped_flags"] == len(rec.flags[::10])


def test_config_and_input_errors():
    with pytest.raises(ValueError, match="method"):
        ChainConfig(method="das")
    with pytest.raises(ValueError, match="z_min"):
        ChainConfig(z_min=0.1, z_max=0.0)


def test_live_updates_end_with_the_batch_image(flight):
    cfg = ChainConfig(eps_r=4.0, average_scope="sweep", h_ref=1.5, area=(0.0, 1.5, 0.0, 2.5))
    batch = run_chain(flight, cfg).images["psm"]
    live = LiveImager(cfg, cfg.area)
    for s in np.unique(flight.sweep):
        img = live.add_sweep(flight.select(flight.sweep == s))
    assert live.n_sweeps == np.unique(flight.sweep).size
    assert live.result.counts["live_rows_updated"] > 0
    np.testing.assert_array_equal(img.x, batch.x)
    diff = np.abs(img.data - batch.data).max() / np.abs(batch.data).max()
    assert diff < 1e-4


def test_live_requires_fixed_choices():
    with pytest.raises(ValueError, match="average_scope"):
        LiveImager(ChainConfig(h_ref=1.5), (0, 1, 0, 1))
    with pytest.raises(ValueError, match="reference height"):
        LiveImager(ChainConfig(average_scope="sweep"), (0, 1, 0, 1))


def test_both_methods_focus_the_point(flight):
    res = run_chain(flight, ChainConfig(eps_r=4.0, method="both", z_min=-0.3))
    assert set(res.images) == {"psm", "masked-sar"}
    for img in res.images.values():
        err = np.abs(peak_xyz(img) - np.array(TARGET[:3]))
        assert err[0] <= 0.05 and err[1] <= 0.05 and err[2] <= 0.01 + 1e-9


def test_separate_channel_interpolation_also_focuses(flight):
    res = run_chain(flight, ChainConfig(eps_r=4.0, interp_channels="separate"))
    err = np.abs(peak_xyz(res.images["psm"]) - np.array(TARGET[:3]))
    assert err[0] <= 0.05 and err[1] <= 0.05 and err[2] <= 0.01 + 1e-9
    assert "masked_cells_g1_c0" in res.counts


def test_array_3x4_bistatic_channels_focus_jointly():
    """12 channels, TX-RX offsets up to 0.8 m, sweeps 0.4 m apart: joint CMP interpolation focuses the point;
    per-channel interpolation has nothing to interpolate (sweeps too sparse) and says so."""
    from helpers_chain_synth import array_3x4_flight

    target = (0.83, 1.21, -0.12)
    rec = array_3x4_flight(target)
    img = run_chain(rec, ChainConfig(eps_r=4.0)).images["psm"]
    err = np.abs(peak_xyz(img) - np.array(target))
    assert err[0] <= 0.05 and err[1] <= 0.05 and err[2] <= 0.01 + 1e-9
    with pytest.raises(ValueError, match="no grid cell"):
        run_chain(rec, ChainConfig(eps_r=4.0, interp_channels="separate"))
