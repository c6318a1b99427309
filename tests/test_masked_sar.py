"""Masked SAR: closed-form point scatterers focus where they are; the numba kernel matches a slow reference."""

import numpy as np
import pytest
from scipy.optimize import brentq

from scenarios.benchmarks.masked_sar import bench_masked_sar_ied
from gprsar.chain.masked_sar import analytic_traces, masked_sar_image, scans_in_mask_count
from gprsar.scene import C0

F0, SIGMA_T = 2.0e9, 0.4e-9  # Gabor pulse: 2 GHz carrier, 0.4 ns envelope (spectrum well inside 0.8-3.2 GHz)
F_MIN, F_MAX = 0.8e9, 3.2e9


def refracted_time(ax: float, ay: float, ah: float, p: np.ndarray, eps_r: float) -> float:
    """One-way time [s] antenna (ax, ay, ah) -> point p (z < 0), interface point from Snell's law by brentq."""
    rho, d, n = np.hypot(p[0] - ax, p[1] - ay), -p[2], np.sqrt(eps_r)
    if d <= 0.0:  # at or above the surface: straight path in air
        return np.hypot(rho, ah - p[2]) / C0
    if rho < 1e-12:
        return (ah + n * d) / C0
    def snell(r):
        return r / np.hypot(ah, r) - n * (rho - r) / np.hypot(d, rho - r)
    r = brentq(snell, 0.0, rho, xtol=1e-14)
    return (np.hypot(ah, r) + n * np.hypot(d, rho - r)) / C0


def survey(offset: float, height: float = 1.0, seed: int = 0):
    """A 1.2 m x 1.6 m grid of positions (5 cm x 4 cm) with height jitter; TX/RX offset +-offset across-track."""
    rng = np.random.default_rng(seed)
    X, Y = np.meshgrid(np.arange(-0.6, 0.6001, 0.05), np.arange(-0.8, 0.8001, 0.04), indexing="ij")
    X, Y = X.ravel(), Y.ravel()
    H = height + rng.uniform(-0.03, 0.03, X.size)
    return np.c_[X - offset, Y, H], np.c_[X + offset, Y, H]


def synth(tx, rx, points, eps_r, dt=25e-12, ns=600, t0=0.0, noise=0.0, seed=0):
    """Real traces: a Gabor pulse per point at its exact bistatic refracted delay."""
    t = t0 + dt * np.arange(ns)
    tr = np.zeros((tx.shape[0], ns))
    for p in points:
        tau = np.array([refracted_time(*a, p, eps_r) + refracted_time(*b, p, eps_r) for a, b in zip(tx, rx)])
        d = t[None, :] - tau[:, None]
        tr += np.cos(2 * np.pi * F0 * d) * np.exp(-0.5 * (d / SIGMA_T) ** 2)
    tr += noise * np.random.default_rng(seed).standard_normal(tr.shape)
    return tr.astype(np.float32)


GX = np.round(np.arange(-0.2, 0.2001, 0.02), 6)
GY = GX.copy()
GZ = np.round(-0.01 * np.arange(31), 6)


@pytest.mark.parametrize("eps_r", [1.0, 4.0])
@pytest.mark.parametrize("offset", [0.0, 0.1])
def test_point_scatterer_focuses_within_one_voxel(eps_r, offset):
    p = np.array([0.03, -0.05, -0.17])
    tx, rx = survey(offset)
    traces = synth(tx, rx, [p], eps_r)
    img = masked_sar_image(tx, rx, traces, 0.0, 25e-12, GX, GY, GZ, eps_r, 2.0, 2.0, F_MIN, F_MAX)
    assert img.dtype == np.complex64 and img.shape == (GX.size, GY.size, GZ.size)
    k = np.unravel_index(np.argmax(np.abs(img)), img.shape)
    true = (np.argmin(np.abs(GX - p[0])), np.argmin(np.abs(GY - p[1])), np.argmin(np.abs(GZ - p[2])))
    assert all(abs(int(a) - int(b)) <= 1 for a, b in zip(k, true)), (k, true)
    # coherent: the peak is close to the number of scans times the unit pulse amplitude
    assert np.abs(img).max() > 0.8 * tx.shape[0]


def test_wrong_permittivity_defocuses_depth():
    p = np.array([0.0, 0.0, -0.2])
    tx, rx = survey(0.05)
    traces = synth(tx, rx, [p], 4.0)
    img = masked_sar_image(tx, rx, traces, 0.0, 25e-12, GX, GY, GZ, 1.0, 2.0, 2.0, F_MIN, F_MAX)
    k = np.unravel_index(np.argmax(np.abs(img)), img.shape)
    assert GZ[k[2]] < -0.3 + 1e-9 or abs(GZ[k[2]] - p[2]) > 0.05  # free-space focusing puts it far too deep


def reference_image(tx, rx, traces, t0, dt, x, y, z, eps_r, mask_along, mask_across, weighting="none"):
    """Slow, obvious masked SAR: exact delays, analytic signal evaluated by a direct band-limited DFT sum."""
    n, ns = traces.shape
    L = 8 * ns
    f = np.fft.rfftfreq(L, dt)
    band = (f >= F_MIN) & (f <= F_MAX)
    X = np.fft.rfft(traces.astype(np.float64), n=L, axis=1)[:, band]
    fb = f[band]
    out = np.zeros((x.size, y.size, z.size), dtype=np.complex128)
    cx, cy = 0.5 * (tx[:, 0] + rx[:, 0]), 0.5 * (tx[:, 1] + rx[:, 1])
    for i, xv in enumerate(x):
        for j, yv in enumerate(y):
            for k, zv in enumerate(z):
                p = np.array([xv, yv, zv])
                for s in range(n):
                    if abs(cx[s] - xv) > mask_across / 2 or abs(cy[s] - yv) > mask_along / 2:
                        continue
                    tt = refracted_time(*tx[s], p, eps_r)
                    trr = refracted_time(*rx[s], p, eps_r)
                    tau = tt + trr - t0
                    if not (0.0 <= tau <= (ns - 1) * dt):
                        continue
                    val = 2.0 / L * np.sum(X[s] * np.exp(2j * np.pi * fb * tau))
                    w = (C0 * tt) * (C0 * trr) if weighting == "spreading" else 1.0
                    out[i, j, k] += w * val
    return out


@pytest.mark.parametrize("weighting", ["none", "spreading"])
def test_kernel_matches_slow_reference(weighting):
    rng = np.random.default_rng(3)
    n = 40
    cxy = rng.uniform(-0.4, 0.4, (n, 2))
    tx = np.c_[cxy[:, 0] - 0.06, cxy[:, 1] + 0.01, rng.uniform(0.9, 1.1, n)]
    rx = np.c_[cxy[:, 0] + 0.06, cxy[:, 1] - 0.01, rng.uniform(0.9, 1.1, n)]
    pts = [np.array([0.02, 0.01, -0.08]), np.array([-0.1, 0.05, -0.15])]
    t0, dt = 2e-9, 25e-12
    traces = synth(tx, rx, pts, 4.0, dt=dt, ns=480, t0=t0, noise=0.05, seed=4)
    x = np.array([-0.1, 0.0, 0.05])
    y = np.array([-0.05, 0.02, 0.1])
    z = np.array([0.0, -0.08, -0.15, -0.2])
    args = (tx, rx, traces, t0, dt, x, y, z, 4.0, 0.6, 0.4)
    img = masked_sar_image(*args, F_MIN, F_MAX, weighting=weighting)
    ref = reference_image(*args, weighting=weighting)
    assert np.abs(ref).max() > 0
    err = np.abs(img - ref).max() / np.abs(ref).max()
    assert err < 0.01, err  # measured ~0.2 %: baseband linear interpolation at 16 samples per cycle


def test_scans_outside_the_mask_do_not_contribute():
    tx, rx = survey(0.05)
    traces = synth(tx, rx, [np.array([0.0, 0.0, -0.1])], 4.0)
    x = np.array([0.0, 3.0])  # the second column lies 2.4 m beyond the last scan: no scan in its 2 m mask
    img = masked_sar_image(tx, rx, traces, 0.0, 25e-12, x, GY, GZ, 4.0, 2.0, 2.0, F_MIN, F_MAX)
    assert np.all(img[1] == 0) and np.abs(img[0]).max() > 0
    counts = scans_in_mask_count(tx, rx, GX, GY, 0.5, 0.3)
    cx, cy = 0.5 * (tx[:, 0] + rx[:, 0]), 0.5 * (tx[:, 1] + rx[:, 1])
    brute = np.array([[np.sum((np.abs(cx - a) <= 0.15) & (np.abs(cy - b) <= 0.25)) for b in GY] for a in GX])
    np.testing.assert_array_equal(counts, brute)


def test_analytic_traces_envelope_and_carrier():
    dt, ns, tau = 25e-12, 400, 4.0e-9
    t = dt * np.arange(ns)
    d = t - tau
    tr = (np.cos(2 * np.pi * F0 * d) * np.exp(-0.5 * (d / SIGMA_T) ** 2))[None].astype(np.float32)
    ana = analytic_traces(tr, dt, F_MIN, F_MAX)
    ta = ana.dt * np.arange(ana.samples.shape[1])
    env = np.exp(-0.5 * ((ta - tau) / SIGMA_T) ** 2)
    np.testing.assert_allclose(np.abs(ana.samples[0]), env, atol=5e-3)
    np.testing.assert_allclose(ana.samples[0].real, env * np.cos(2 * np.pi * F0 * (ta - tau)), atol=5e-3)
    assert 2 * np.pi * ana.fc * ana.dt <= np.pi / 4 + 1e-12


def test_bad_input_is_rejected():
    tx, rx = survey(0.05)
    traces = np.zeros((tx.shape[0], 100), np.float32)
    args = (0.0, 25e-12, GX, GY, GZ, 4.0, 2.0, 2.0, F_MIN, F_MAX)
    below = tx.copy()
    below[0, 2] = -0.1
    with pytest.raises(ValueError, match="above the surface"):
        masked_sar_image(below, rx, traces, *args)
    with pytest.raises(ValueError, match=r"\[N, 3\]"):
        masked_sar_image(tx[:-1], rx, traces, *args)
    with pytest.raises(ValueError, match="Nyquist"):
        masked_sar_image(tx, rx, traces, 0.0, 25e-12, GX, GY, GZ, 4.0, 2.0, 2.0, F_MIN, 30e9)
    with pytest.raises(ValueError, match="mask"):
        masked_sar_image(tx, rx, traces, 0.0, 25e-12, GX, GY, GZ, 4.0, 0.0, 2.0, F_MIN, F_MAX)
    with pytest.raises(ValueError, match="weighting"):
        masked_sar_image(tx, rx, traces, *args, weighting="magic")
    with pytest.raises(ValueError, match="below every antenna"):
        masked_sar_image(tx, rx, traces, 0.0, 25e-12, GX, GY, np.array([2.0]), 4.0, 2.0, 2.0, F_MIN, F_MAX)


def test_bench_runs_on_a_short_strip():
    r = bench_masked_sar_ied(threads=2, length=2.5)  # first target at (1.0, 2.0, -0.10) lies in the strip
    assert r["name"] == "masked_sar_ied" and r["seconds"] > 0 and r["peak_mb"] > 0
    assert r["params"]["voxel_scan_pairs"] > 0 and "kernel" in r["note"]
    assert r["params"]["peak_voxel"] == pytest.approx([1.0, 2.0, -0.10], abs=0.051)
