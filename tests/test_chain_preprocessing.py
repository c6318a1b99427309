"""Early preprocessing (M-sequence correlation, band limit), subsampling, average subtraction, SVD filter,
radar height estimation."""

import numpy as np
import pytest
from helpers_chain_synth import make_records, pulses, surface_delay, two_way_delay

from gprsar.chain.average_subtraction import subtract_average
from gprsar.chain.early_preprocessing import band_limit, band_window, mseq_impulse_response, time_window
from gprsar.chain.height_correction import corrected_heights, envelope, estimate_height
from gprsar.chain.subsampling import select_scans
from gprsar.chain.svd_filter import svd_filter
from gprsar.io import flags as fl
from gprsar.scene import C0


def mseq(order=9):
    """Maximum-length sequence from a Fibonacci LFSR (taps of x^9 + x^5 + 1), +-1 (written here)."""
    reg = [1] * order
    out = []
    for _ in range(2**order - 1):
        out.append(reg[-1])
        fb = reg[4] ^ reg[8]
        reg = [fb] + reg[:-1]
    return 2 * np.array(out, np.int8) - 1


def test_mseq_correlation_recovers_delayed_echoes():
    code = mseq()
    chip = 1 / 6e9
    n = code.size
    # raw record: one sample per chip, the periodic code echoed at two delays (integer chips) with gains
    raw = 0.8 * np.roll(code, 40) - 0.3 * np.roll(code, 97)
    raw = np.vstack([raw, np.roll(code, 10)]).astype(np.float32)
    dt = 50e-12
    ir = mseq_impulse_response(raw, chip, code, dt, 400)
    t = dt * np.arange(400)
    k1 = np.argmin(np.abs(t - 40 * chip))
    k2 = np.argmin(np.abs(t - 97 * chip))
    assert abs(int(np.argmax(ir[0])) - k1) <= 1 and ir[0].max() == pytest.approx(0.8, abs=0.03)
    assert abs(int(np.argmin(ir[0])) - k2) <= 1 and ir[0].min() == pytest.approx(-0.3, abs=0.03)
    # band limited, the correlation is the band pulse at each delay (the code spectrum is flat)
    bl = band_limit(ir, dt, 1e9, 3e9)
    # a unit sample at the chip rate is a band pulse of area chip: chip / dt times the unit pulse at rate dt
    expect = pulses(np.array([[40 * chip, 97 * chip]]), np.array([0.8, -0.3]), 400, dt, 0.0, 1e9, 3e9) * chip / dt
    scale = np.abs(expect).max()
    assert np.max(np.abs(bl[0, 20:380] - expect[0, 20:380])) < 0.05 * scale
    assert t[np.argmax(ir[1])] == pytest.approx(10 * chip, abs=dt)


def test_mseq_rejects_bad_code():
    with pytest.raises(ValueError, match="mseq_code"):
        mseq_impulse_response(np.zeros((1, 8)), 1e-10, np.array([0, 1, 1]), 5e-11, 10)


def test_band_limit_keeps_band_and_removes_outside():
    dt, n = 50e-12, 1024
    t = dt * np.arange(n)
    inband = np.sin(2 * np.pi * 2e9 * t)
    out_band = np.sin(2 * np.pi * 5e9 * t) + np.sin(2 * np.pi * 0.2e9 * t)
    y = band_limit(np.vstack([inband, out_band]).astype(np.float32), dt, 1e9, 3e9)
    mid = slice(200, 800)
    assert np.std(y[0, mid]) == pytest.approx(np.std(inband[mid]), rel=0.05)
    assert np.std(y[1, mid]) < 0.02
    assert band_window(np.array([0.5e9, 1e9, 2e9, 3e9, 3.5e9]), 1e9, 3e9).tolist()[0] == 0
    with pytest.raises(ValueError, match="Nyquist"):
        band_limit(np.zeros((1, 64), np.float32), 1e-9, 1e8, 6e8)


def test_time_window_tapers_outside():
    t = np.arange(100) * 1e-10
    y = time_window(np.ones((1, 100), np.float32), t, 2e-9, 6e-9, taper=1e-9)
    assert y[0, 40] == 1 and y[0, 0] == 0 and y[0, 99] == 0 and 0 < y[0, 15] < 1


def test_subsampling_limits_oversampling_and_drops_flagged():
    rng = np.random.default_rng(0)
    y = np.concatenate([np.arange(0, 2, 0.01), np.full(300, 1.025) + rng.normal(0, 0.002, 300)])  # hover at 1 m
    pos = np.column_stack([np.full(y.size, 0.02), y, np.full(y.size, 1.5)])
    flags = np.zeros(y.size, np.uint8)
    flags[5] = fl.CORRUPT_FRAME
    flags[7] = fl.POS_RTK_FLOAT
    rec = make_records(pos, pos, np.zeros((y.size, 8)), 5e-11, 0, 1e9, 3e9, sweep=np.zeros(y.size, np.int32),
                       direction=np.ones(y.size, np.int8), flags=flags)
    keep, rep = select_scans(rec, 0.05)
    assert rep.n_dropped_flags == 2 and 5 not in keep and 7 not in keep
    assert rep.max_per_cell_before > 250
    counts = np.bincount(np.floor(pos[keep, 1] / 0.05).astype(int))
    assert counts.max() == 1 and counts.size == 40 and counts.min() == 1  # every cell kept once, hover thinned
    assert rep.n_selected == keep.size == 40
    assert rep.n_dropped_oversampled == y.size - 2 - 40


def test_average_subtraction_per_group():
    x = np.vstack([np.ones((3, 4)), 2 * np.ones((2, 4))]).astype(np.float32)
    x[0, 0] = 4
    y = subtract_average(x, np.array([0, 0, 0, 1, 1]))
    assert np.allclose(y[3:], 0) and y[0, 0] == pytest.approx(2) and y[1, 0] == pytest.approx(-1)


def test_svd_filter_removes_surface_and_keeps_point_echo():
    dt, t0, nt, h = 50e-12, 5e-9, 400, 1.5
    y = np.arange(-1.5, 1.5, 0.02)
    pos = np.column_stack([np.zeros(y.size), y, h + 0.002 * np.sin(y)])
    tgt = np.array([0.0, 0.0, -0.3])
    surf = pulses(surface_delay(pos, pos), 20.0 * np.ones(y.size), nt, dt, t0, 1e9, 3e9)
    point = pulses(two_way_delay(pos, pos, tgt, 4.0), np.ones(y.size), nt, dt, t0, 1e9, 3e9)
    tracks = np.zeros(y.size, int)
    out_s, rep = svd_filter(surf, pos[:, :2], tracks, y, distance=1.0, components=1)
    out_p, _ = svd_filter(surf + point, pos[:, :2], tracks, y, distance=1.0, components=1)
    db = lambda a, b: 20 * np.log10(np.abs(a).max() / np.abs(b).max())
    assert db(surf, out_s) > 20  # surface suppressed by more than 20 dB
    near = np.abs(y) < 0.3
    kept = out_p[near] - out_s[near]  # the filter is linear once the subspace is fixed by the strong surface
    assert abs(db(point[near], out_p[near] - out_s[near])) < 3
    assert abs(db(point[near], kept)) < 3 and rep["windows"] > 3


def test_svd_filter_is_exact_projection_in_one_window():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(10, 32)).astype(np.float32)
    out, _ = svd_filter(x, np.column_stack([np.zeros(10), np.arange(10.0)]), np.zeros(10), np.arange(10),
                        distance=100.0, components=2)
    u, s, vt = np.linalg.svd(x.astype(np.float64), full_matrices=False)
    ref = x - (u[:, :2] * s[:2]) @ vt[:2]
    np.testing.assert_allclose(out, ref, atol=1e-4)


def test_radar_height_from_surface_echo():
    dt, t0, nt = 50e-12, 0.0, 512
    h = np.array([1.2, 1.5, 1.83])
    a = 0.2
    tx = np.column_stack([np.full(3, -a), np.zeros(3), h])
    rx = np.column_stack([np.full(3, a), np.zeros(3), h])
    coupling = np.full(3, 2 * a / C0)
    tr = pulses(np.column_stack([coupling, surface_delay(tx, rx)]), np.array([3.0, 1.0]), nt, dt, t0, 1e9, 3e9)
    est, ok = estimate_height(tr, t0, dt, a)
    assert ok.all()
    np.testing.assert_allclose(est, h, atol=0.005)
    hc, used = corrected_heights(np.array([1.25, 1.5, 1.2]), est, ok, 0.3)
    assert used.tolist() == [True, True, False] and hc[2] == 1.2
    assert envelope(np.sin(np.linspace(0, 40, 400))[None]).mean() == pytest.approx(1, abs=0.05)


def test_svd_filter_matches_slow_window_loop():
    """Two tracks of different lengths, many overlapping windows: equals an explicit per-window SVD loop."""
    rng = np.random.default_rng(2)
    lens = [37, 23]
    x = rng.normal(size=(sum(lens), 16)).astype(np.float32) + 3.0
    tracks = np.repeat([0, 1], lens)
    order = np.concatenate([np.arange(n)[::-1] for n in lens])  # acquisition order reversed in the file
    pos = np.column_stack([np.zeros(len(x)), order * 0.1])
    out, rep = svd_filter(x, pos, tracks, order, distance=0.8, components=1, step=0.1)
    n = 8
    ref = np.zeros_like(x, dtype=np.float64)
    wsum = np.zeros(len(x))
    w = np.hanning(n + 2)[1:-1]
    for t, m in enumerate(lens):
        rows = np.nonzero(tracks == t)[0]
        rows = rows[np.argsort(order[rows])]
        starts = list(range(0, m - n + 1, n // 2))
        if starts[-1] != m - n:
            starts.append(m - n)
        for s0 in starts:
            r = rows[s0:s0 + n]
            u, sv, vt = np.linalg.svd(x[r].astype(np.float64), full_matrices=False)
            ref[r] += w[:, None] * (x[r] - sv[0] * np.outer(u[:, 0], vt[0]))
            wsum[r] += w
    ref /= wsum[:, None]
    assert rep["window_len"] == n
    np.testing.assert_allclose(out, ref, atol=1e-4)
