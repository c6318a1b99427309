"""Coverage analysis: sampling criterion, cell grid, samples per cell, seed 001 Table I / Table III, CLI."""

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from gprsar.io.dataset import write_dataset
from gprsar.io.records import ScanRecords
from gprsar.radar.array_presets import array_preset
from gprsar.scene import C0
from sim.coverage import (cell_edges, cell_sizes, coverage_stats, dataset_positions, measurement_positions,
                          plan_coverage, samples_per_cell_map, theoretical_plan)
from sim.plan.sweep_patterns import cmp_offsets_across, plan_survey

A3X4 = array_preset("array-3x4")
DOMAIN = (-0.4, 0.4, -0.4, 0.4)
ROOT = Path(__file__).resolve().parents[1]

# seed 001 Table I (theoretical, 0.8 m x 0.8 m, 2 cm along-track step): mean, std, coverage %, sweeps
TABLE_I = {"U-40": (0.83, 0.88, 54.55, 3), "U-20": (1.78, 0.83, 100.0, 7),
           "3X-80": (1.31, 0.95, 73.21, 3), "3X-40": (2.75, 1.01, 100.0, 9)}


def test_cell_sizes_eq3():
    lam = C0 / 3e9
    along, across = cell_sizes("criterion")
    assert along / lam == pytest.approx(0.45, abs=0.005) and across / lam == pytest.approx(0.79, abs=0.005)
    assert cell_sizes("nyquist") == pytest.approx((lam / 2, lam / 2))
    with pytest.raises(ValueError, match="cell"):
        cell_sizes("huge")


def test_grid_of_table1_domain():
    ex, ey = cell_edges(DOMAIN, *cell_sizes())
    assert (len(ex) - 1, len(ey) - 1) == (11, 19)  # 209 cells: 114/209 = 54.55 %, 153/209 = 73.21 %
    assert np.allclose(0.5 * (ex[:-1] + ex[1:])[[0, -1]], [-0.4, 0.4])  # nodes on the domain edges


def _slow_counts(pos, area, along, across):
    """Slow reference: nearest-node assignment point by point."""
    ex, ey = cell_edges(area, along, across)
    cx, cy = 0.5 * (ex[:-1] + ex[1:]), 0.5 * (ey[:-1] + ey[1:])
    out = np.zeros((cx.size, cy.size), dtype=int)
    for x, y in pos:
        if ex[0] <= x <= ex[-1] and ey[0] <= y <= ey[-1]:
            i = int(np.argmin(np.abs(cx - x)))
            j = int(np.argmin(np.abs(cy - y)))
            out[i, j] += 1
    return out


def test_samples_per_cell_map_vs_reference():
    rng = np.random.default_rng(1)
    pos = rng.uniform(-0.5, 0.5, (3000, 2))
    along, across = cell_sizes()
    assert np.array_equal(samples_per_cell_map(pos, DOMAIN, along, across), _slow_counts(pos, DOMAIN, along, across))


def test_stats_of_one_sample_per_cell():
    ex, ey = cell_edges(DOMAIN, 0.05, 0.1)
    cx, cy = 0.5 * (ex[:-1] + ex[1:]), 0.5 * (ey[:-1] + ey[1:])
    pos = np.array([(x, y) for x in cx for y in cy])
    st = coverage_stats(pos, DOMAIN, 0.05, 0.1)
    assert st["samples_per_cell_mean"] == 1.0 and st["samples_per_cell_std"] == 0.0 and st["coverage_pct"] == 100
    st = coverage_stats(pos[: len(pos) // 2], DOMAIN, 0.05, 0.1)
    assert st["coverage_pct"] == pytest.approx(100 * (len(pos) // 2) / len(pos))


def test_bad_positions():
    with pytest.raises(ValueError, match=r"\[M, 2\]"):
        coverage_stats(np.zeros((4, 3)), DOMAIN, 0.05, 0.05)
    with pytest.raises(ValueError, match="non-finite"):
        coverage_stats(np.array([[np.nan, 0.0]]), DOMAIN, 0.05, 0.05)
    with pytest.raises(ValueError, match="area"):
        coverage_stats(np.zeros((1, 2)), (1, 0, 0, 1), 0.05, 0.05)


@pytest.mark.parametrize("scheme", list(TABLE_I))
def test_table1(scheme):
    mean, std, cov, sweeps = TABLE_I[scheme]
    plan = theoretical_plan(scheme, DOMAIN, A3X4)
    pos, sw, _ = measurement_positions(plan, A3X4, step=0.02, heading="nose-forward")  # as in the module doc
    st = coverage_stats(pos, DOMAIN, *cell_sizes(), sweep_ids=sw)
    assert st["sweeps"] == sweeps
    assert st["samples_per_cell_mean"] == pytest.approx(mean, rel=0.05)
    assert st["coverage_pct"] == pytest.approx(cov, abs=5.0)
    # the spread depends on how the switching sequence falls along-track, which the paper does not give
    assert st["samples_per_cell_std"] == pytest.approx(std, rel=0.25)


def test_measurement_positions_follow_switching_sequence():
    plan = plan_survey(DOMAIN, "U-40", A3X4, 1.5, 0.5, margin_along=0.0)
    pos, sw, ch = measurement_positions(plan, A3X4, step=0.02, heading="nose-forward")
    n_trig = 41  # 0.8 m / 2 cm + 1 per sweep
    assert len(pos) == len(plan.sweeps) * n_trig * 2
    s0 = plan.sweeps[0]
    first = (sw == s0.index)
    # the first trigger (at the area entry) records step i): TX1-RX1 and TX1-RX3
    assert list(ch[first][np.argsort(pos[first, 1], kind="stable")][:2]) in ([0, 2], [2, 0])
    x_expect = s0.x + cmp_offsets_across(A3X4, s0.direction)[ch[first]]
    assert np.allclose(pos[first, 0], x_expect)
    back = sw == plan.sweeps[1].index
    assert np.allclose(pos[back, 0], plan.sweeps[1].x + A3X4.cmp_offsets_body()[ch[back], 1])
    pos_f, _, _ = measurement_positions(plan, A3X4, step=0.02, heading="fixed")
    assert not np.allclose(pos_f[back, 0], pos[back, 0])
    assert np.array_equal(measurement_positions(plan, A3X4, step=0.02)[0], pos_f)  # the default heading is fixed
    # default step: speed x step duration (2.33 cm at 0.5 m/s)
    pos_t, _, _ = measurement_positions(plan, A3X4)
    assert len(pos_t) < len(pos)
    with pytest.raises(ValueError, match="step"):
        measurement_positions(plan, A3X4, step=0.0)


def _perturbed_stats(scheme, seed):
    area = (0.0, 4.5, 0.0, 12.0)
    plan = plan_survey(area, scheme, A3X4, 1.5, 0.5)
    pos, sw, _ = measurement_positions(plan, A3X4)
    rng = np.random.default_rng(seed)
    n = len(plan.sweeps)
    pos = pos.copy()
    offset = rng.normal(0.0, 0.05, n)  # cross-track error of each sweep [m]
    phase = rng.uniform(0, 2 * np.pi, n)
    pos[:, 0] += offset[sw] + 0.03 * np.sin(2 * np.pi * pos[:, 1] / 4.0 + phase[sw])
    pos[:, 1] += rng.normal(0.0, 0.01, len(pos))
    return coverage_stats(pos, area, *cell_sizes(), sweep_ids=sw), plan_coverage(plan, A3X4)


@pytest.mark.parametrize("seed", [0, 1])
def test_table3_trend_on_perturbed_positions(seed):
    u, u_theory = _perturbed_stats("U-20", seed)
    x, x_theory = _perturbed_stats("3X-40", seed)
    # seed 001 Table III (flown): 3X-40 more samples per cell and more coverage, U-20 the smaller spread
    assert x["samples_per_cell_mean"] > u["samples_per_cell_mean"]
    assert u["samples_per_cell_std"] < x["samples_per_cell_std"]
    assert x["coverage_pct"] > u["coverage_pct"]
    # deviations from the planned path lose coverage, more so for the sparser scheme
    assert u["coverage_pct"] < u_theory["coverage_pct"] and x["coverage_pct"] < x_theory["coverage_pct"]
    assert u_theory["coverage_pct"] - u["coverage_pct"] > x_theory["coverage_pct"] - x["coverage_pct"]


def _run(*args):
    return subprocess.run([sys.executable, "-m", "scenarios.coverage", *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)


def test_cli_json():
    r = _run("--scheme", "U-40", "--area", "0.8x0.8", "--step", "0.02", "--json")
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stdout.splitlines() if ln.strip()]
    assert len(lines) == 1
    d = json.loads(lines[0])
    for k in ("scheme", "samples_per_cell_mean", "samples_per_cell_std", "coverage_pct", "sweeps"):
        assert k in d
    assert d["scheme"] == "U-40" and d["sweeps"] == 3
    assert d["samples_per_cell_mean"] == pytest.approx(0.83, rel=0.05)


def test_cli_bad_scheme():
    r = _run("--scheme", "Q-40", "--area", "0.8x0.8", "--json")
    assert r.returncode == 2 and "scheme" in r.stderr and r.stdout == ""


def _records(tx, rx, flags, sweep, attrs):
    """Scans at the given antenna positions, written by the project's writer (no A-scan content needed)."""
    n = len(tx)
    return ScanRecords(samples=np.zeros((n, 4), np.float32), time=np.arange(n, dtype=float),
                       channel=np.zeros(n, np.int16), tx_pos=tx, rx_pos=rx, flags=flags,
                       channels=np.array([[0, 0]], np.int16), tx_offset_body=np.zeros((1, 3)),
                       rx_offset_body=np.zeros((1, 3)), dt=1e-10, t0=0.0, f_min=1e9, f_max=3e9, sweep=sweep,
                       attrs=attrs)


def test_cli_dataset(tmp_path):
    # a flown dataset: the theoretical U-20 positions with a TX/RX pair around each CMP, one row per scan
    area = (0.0, 1.0, 0.0, 2.0)
    plan = plan_survey(area, "U-20", A3X4, 1.5, 0.5)
    pos, sw, _ = measurement_positions(plan, A3X4, step=0.02)
    n = len(pos)
    tx = np.column_stack([pos[:, 0] - 0.05, pos[:, 1], np.full(n, 1.5)])
    rx = np.column_stack([pos[:, 0] + 0.05, pos[:, 1], np.full(n, 1.5)])
    flags = np.zeros(n, dtype=np.uint8)
    flags[:10] = 1 << 6  # OFF_SWEEP: dropped
    path = tmp_path / "dataset.h5"
    write_dataset(path, _records(tx, rx, flags, sw.astype(np.int32), {"area": np.array(area)}))
    r = _run("--dataset", str(path), "--json", "--png", str(tmp_path / "map.png"))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    expect = coverage_stats(pos[10:], area, *cell_sizes(), sweep_ids=sw[10:])
    assert d["samples_per_cell_mean"] == pytest.approx(expect["samples_per_cell_mean"])
    assert d["coverage_pct"] == pytest.approx(expect["coverage_pct"]) and d["sweeps"] == expect["sweeps"]
    assert (tmp_path / "map.png").stat().st_size > 1000


def test_dataset_written_by_project_writer(tmp_path):
    rng = np.random.default_rng(2)
    n = 50
    rec = _records(rng.uniform(0, 1, (n, 3)), rng.uniform(0, 1, (n, 3)), np.zeros(n, np.uint8),
                   np.arange(n, dtype=np.int32) // 10, {"area": np.array([0.0, 1.0, 0.0, 1.0])})
    write_dataset(tmp_path / "d.h5", rec)
    pos, sw, area = dataset_positions(tmp_path / "d.h5")
    assert np.allclose(pos, 0.5 * (rec.tx_pos + rec.rx_pos)[:, :2])
    assert area == (0.0, 1.0, 0.0, 1.0) and np.array_equal(sw, rec.sweep)


def test_dataset_errors(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        dataset_positions(tmp_path / "missing.h5")
    (tmp_path / "junk.h5").write_text("not hdf5")
    with pytest.raises(ValueError, match="HDF5"):
        dataset_positions(tmp_path / "junk.h5")
    with h5py.File(tmp_path / "empty.h5", "w") as f:  # a format attribute alone is no dataset
        f.attrs["format"] = "gprsar-dataset"
    with pytest.raises(ValueError, match="version"):
        dataset_positions(tmp_path / "empty.h5")
    write_dataset(tmp_path / "noarea.h5", _records(np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(3, np.uint8),
                                                   None, {}))
    r = _run("--dataset", str(tmp_path / "noarea.h5"), "--json")
    assert r.returncode == 2 and "--area" in r.stderr
