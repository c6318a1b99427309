"""scenarios.figures: every figure writes a readable PNG of a sensible size; helpers checked against references."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image as PILImage

from gprsar.image import Image3D
from gprsar.detect.detection import Detection
from gprsar.scene import Target
from scenarios import figures as F
from sim.coverage import samples_per_cell_map
from sim.plan.survey_plan import SurveyPlan, Sweep

AREA = (0.0, 1.6, 0.0, 3.0)
TARGETS = [
    Target("PMN-1", "disk", 0.5, 0.8, 0.05, diameter=0.11, height=0.05, id="i"),
    Target("box", "box", 1.1, 1.8, 0.10, length=0.3, width=0.15, height=0.08, yaw_deg=30.0, id="ii"),
    Target("pipe", "cylinder", 0.8, 2.5, 0.155, diameter=0.08, length=0.5, yaw_deg=90.0, id="iii"),
    Target("PMA", "disk", 1.2, 0.6, 0.054, diameter=0.14, height=0.04, id="iv"),
]


def make_image(dxy: float = 0.02, dz: float = 0.01, seed: int = 0) -> Image3D:
    """Gaussian blobs (sigma 4 cm across, 2 cm in z) at the targets' tops over weak complex noise."""
    rng = np.random.default_rng(seed)
    x = np.arange(-0.2, 1.8 + 1e-9, dxy)
    y = np.arange(-0.2, 3.2 + 1e-9, dxy)
    z = -np.arange(0.0, 0.3 + 1e-9, dz)
    X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
    data = 0.01 * (rng.standard_normal(X.shape) + 1j * rng.standard_normal(X.shape))
    for t, amp in zip(TARGETS, (1.0, 0.6, 0.4, 0.8)):
        data += amp * np.exp(-((X - t.x) ** 2 + (Y - t.y) ** 2) / (2 * 0.04**2) - (Z + t.depth) ** 2 / (2 * 0.02**2))
    mask = (X[:, :, 0] > -0.1) & (X[:, :, 0] < 1.7) & (Y[:, :, 0] > -0.1)
    return Image3D(x, y, z, data.astype(np.complex64), mask)


def make_plan() -> SurveyPlan:
    xs = np.arange(0.0, 1.6 + 1e-9, 0.2)
    sweeps = tuple(Sweep(i, float(x), -0.5 if i % 2 == 0 else 3.5, 3.5 if i % 2 == 0 else -0.5, flight=i // 5)
                   for i, x in enumerate(xs))
    return SurveyPlan("U-20", AREA, 1.5, 0.5, sweeps)


def fake_flown(plan: SurveyPlan, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    legs = []
    for s in plan.sweeps:
        yy = np.linspace(s.y_start, s.y_end, 150)
        legs.append(np.c_[s.x + 0.03 * np.sin(3 * yy) + 0.005 * rng.standard_normal(yy.size), yy])
    return np.concatenate(legs)


def png_size(path: Path) -> tuple[int, int]:
    assert path.is_file() and path.stat().st_size > 2000, f"{path} missing or nearly empty"
    with PILImage.open(path) as im:
        assert im.format == "PNG"
        return im.size


def assert_size(path: Path, lo: int = 300, hi: int = 2400) -> tuple[int, int]:
    w, h = png_size(path)
    assert lo <= w <= hi and lo <= h <= hi, f"{path.name} is {w} x {h} px"
    return w, h


@pytest.fixture(scope="module")
def image() -> Image3D:
    return make_image()


def test_planned_vs_flown(tmp_path):
    plan = make_plan()
    flown = fake_flown(plan)
    p = F.plot_planned_vs_flown(plan, flown, AREA, tmp_path / "path.png", measured_xy=flown[::2])
    assert p == tmp_path / "path.png"
    w, h = assert_size(p)
    assert h > w  # a tall area (1.6 m x 3 m) makes a portrait figure
    with pytest.raises(ValueError, match="flown_xy"):
        F.plot_planned_vs_flown(plan, flown[:, :1], AREA, tmp_path / "bad.png")
    with pytest.raises(ValueError, match="area"):
        F.plot_planned_vs_flown(plan, flown, (1.0, 0.0, 0.0, 3.0), tmp_path / "bad.png")


def test_samples_per_cell(tmp_path):
    plan = make_plan()
    counts = samples_per_cell_map(fake_flown(plan), AREA, 0.05, 0.1)
    p = F.plot_samples_per_cell(counts, AREA, 0.1, 0.05, tmp_path / "spc.png", title="U-20 samples per cell")
    assert_size(p)
    with pytest.raises(ValueError, match="cells"):
        F.plot_samples_per_cell(counts[:-1], AREA, 0.1, 0.05, tmp_path / "bad.png")
    with pytest.raises(ValueError, match=">= 0"):
        F.plot_samples_per_cell(-counts - 1, AREA, 0.1, 0.05, tmp_path / "bad.png")


def test_depth_slices_merge_within_one_dz():
    groups = F.depth_slices(TARGETS, dz=0.01)
    assert [len(g) for _, g in groups] == [2, 1, 1]  # 0.05 and 0.054 merge; 0.10, 0.155 stay apart
    assert groups[0][0] == pytest.approx(-0.052)
    assert [t.id for t in groups[0][1]] == ["i", "iv"]
    assert [z for z, _ in F.depth_slices(TARGETS, dz=0.0)] == pytest.approx([-0.05, -0.054, -0.10, -0.155])
    with pytest.raises(ValueError, match="dz"):
        F.depth_slices(TARGETS, dz=-1.0)


def test_horizontal_cuts_one_panel_per_depth(tmp_path, image):
    p3 = F.plot_horizontal_cuts(image, TARGETS, tmp_path / "cuts.png", area=AREA)
    p1 = F.plot_horizontal_cuts(image, TARGETS, tmp_path / "cut1.png", z_values=[-0.05])
    w3, h3 = assert_size(p3)
    w1, h1 = assert_size(p1)
    assert w3 > 2 * w1  # three depth groups -> three panels side by side
    assert abs(h3 - h1) < 0.2 * h1
    with pytest.raises(ValueError, match="db_range"):
        F.plot_horizontal_cuts(image, TARGETS, tmp_path / "bad.png", db_range=0)
    with pytest.raises(ValueError, match="z_values"):
        F.plot_horizontal_cuts(image, TARGETS, tmp_path / "bad.png", z_values=[])
    bad = Image3D(image.x, image.y[:-1], image.z, image.data)
    with pytest.raises(ValueError, match="shape"):
        F.plot_horizontal_cuts(bad, TARGETS, tmp_path / "bad.png")


def test_horizontal_cuts_per_depth(tmp_path, image):
    paths = F.plot_horizontal_cuts_per_depth(image, TARGETS, tmp_path / "cuts", area=AREA)
    assert [p.name for p in paths] == ["cut_depth0052mm.png", "cut_depth0100mm.png", "cut_depth0155mm.png"]
    for p in paths:
        assert_size(p)
    with pytest.raises(ValueError, match="at least one target"):
        F.plot_horizontal_cuts_per_depth(image, [], tmp_path)


def test_horizontal_cuts_without_targets_or_mask(tmp_path, image):
    img = Image3D(image.x, image.y, image.z, np.abs(image.data), None)
    assert_size(F.plot_horizontal_cuts(img, [], tmp_path / "cut.png"))


@pytest.mark.parametrize("axis", ["x", "y"])
def test_vertical_cut(tmp_path, image, axis):
    p = F.plot_vertical_cut(image, TARGETS, tmp_path / f"v{axis}.png", axis=axis)
    w, h = assert_size(p)
    assert w > h
    assert_size(F.plot_vertical_cut(image, TARGETS, tmp_path / f"v{axis}2.png", axis=axis, at=1.0))
    with pytest.raises(ValueError, match="axis"):
        F.plot_vertical_cut(image, TARGETS, tmp_path / "bad.png", axis="z")


def test_detections(tmp_path, image):
    dets = [Detection(t.x + 0.01, t.y - 0.02, -t.depth, 0.1, 0.1, 0.05, s, 30)
            for t, s in zip(TARGETS[:3], (1.0, 0.6, 0.4))]
    dets.append(Detection(0.3, 2.8, -0.2, 0.05, 0.05, 0.05, 0.2, 5))
    assert_size(F.plot_detections(dets, TARGETS, AREA, tmp_path / "d.png", image=image,
                                  matched=[True, True, True, False]))
    assert_size(F.plot_detections(dets, TARGETS, AREA, tmp_path / "d2.png"))
    assert_size(F.plot_detections([], TARGETS, AREA, tmp_path / "d3.png", image=image))
    with pytest.raises(ValueError, match="matched"):
        F.plot_detections(dets, TARGETS, AREA, tmp_path / "bad.png", matched=[True])


def _slow_bscan_columns(samples, along):
    """Obvious reference: average the traces falling in each bin of a regular grid (step = median spacing)."""
    lo, hi = along.min(), along.max()
    d = np.diff(np.sort(along))
    step = max(np.median(d[d > 1e-9]), (hi - lo) / F._BSCAN_MAX_COLUMNS)
    nb = int(math.floor((hi - lo) / step + 1e-9)) + 1
    out = np.full((nb, samples.shape[1]), np.nan)
    for b in range(nb):
        sel = [m for m in range(len(along)) if min(int((along[m] - lo) / step + 0.5), nb - 1) == b]
        if sel:
            out[b] = samples[sel].mean(axis=0)
    return lo + step * np.arange(nb), out


def test_bscan_columns_match_slow_reference():
    rng = np.random.default_rng(3)
    along = np.concatenate([np.linspace(0.0, 1.0, 41), np.linspace(1.6, 2.0, 17), [0.5, 0.5]])
    rng.shuffle(along)
    samples = rng.standard_normal((along.size, 7))
    c_fast, t_fast = F._bscan_columns(samples, along)
    c_slow, t_slow = _slow_bscan_columns(samples, along)
    np.testing.assert_allclose(c_fast, c_slow)
    np.testing.assert_allclose(t_fast, t_slow, equal_nan=True)
    assert np.isnan(t_fast[:, 0]).any()  # the 1.0 .. 1.6 m gap stays empty


def make_scans(n_sweeps: int = 5, per: int = 240, ns: int = 256, seed: int = 2):
    rng = np.random.default_rng(seed)
    dt = 50e-12
    t = 1e-9 + dt * np.arange(ns)
    along = np.concatenate([np.linspace(-0.5, 3.5, per)] * n_sweeps)
    sweep = np.repeat(np.arange(n_sweeps), per)
    sweep[:10] = -1  # off-sweep scans are skipped
    channel = np.tile(np.arange(3), n_sweeps * per // 3)
    samples = 0.05 * rng.standard_normal((along.size, ns)).astype(np.float32)
    k = ((2 * np.hypot(along - 1.0, 0.3) / 0.15e9 + 2e-9) / dt).astype(int)
    for m in range(along.size):  # one hyperbola per sweep
        if k[m] + 3 < ns:
            samples[m, k[m]:k[m] + 3] += (1.0, -1.0, 0.3)
    return samples, t, sweep, channel, along


def test_bscan_single(tmp_path):
    samples, t, sweep, channel, along = make_scans()
    sel = (sweep == 1) & (channel == 0)
    p = F.plot_bscan(samples[sel], t, along[sel], tmp_path / "b.png", title="sweep 1")
    w, h = assert_size(p)
    assert w > h
    with pytest.raises(ValueError, match="t must"):
        F.plot_bscan(samples[sel], t[:-1], along[sel], tmp_path / "bad.png")
    with pytest.raises(ValueError, match="along"):
        F.plot_bscan(samples[sel], t, along[sel][:-1], tmp_path / "bad.png")
    with pytest.raises(ValueError, match="png"):
        F.plot_bscan(samples[sel], t, along[sel], tmp_path / "b.jpg")


def test_bscans_per_sweep(tmp_path):
    samples, t, sweep, channel, along = make_scans()
    paths = F.plot_bscans_per_sweep(samples, t, sweep, channel, along, tmp_path / "bscans", channel_to_plot=1)
    assert [p.name for p in paths] == [f"bscan_sweep{k:03d}_ch01.png" for k in range(5)]
    for p in paths:
        assert_size(p)
    few = F.plot_bscans_per_sweep(samples, t, sweep, channel, along, tmp_path / "few", max_sweeps=3)
    assert [p.name for p in few] == ["bscan_sweep000_ch00.png", "bscan_sweep002_ch00.png", "bscan_sweep004_ch00.png"]
    with pytest.raises(ValueError, match="channel 7"):
        F.plot_bscans_per_sweep(samples, t, sweep, channel, along, tmp_path, channel_to_plot=7)
    with pytest.raises(ValueError, match="max_sweeps"):
        F.plot_bscans_per_sweep(samples, t, sweep, channel, along, tmp_path, max_sweeps=0)
    with pytest.raises(ValueError, match="sweep must"):
        F.plot_bscans_per_sweep(samples, t, sweep[:-1], channel, along, tmp_path)


def test_pscr_bars(tmp_path):
    rt = [{"id": "i", "label": "PMN-1", "pscr_db": {"psm": 18.3, "masked_sar": 21.0}, "detected": True},
          {"id": "ii", "label": "box", "pscr_db": {"psm": 9.0, "masked_sar": None}, "detected": True},
          {"id": "iii", "label": "pipe", "pscr_db": {"psm": -2.0, "masked_sar": 3.0}, "detected": False}]
    assert_size(F.plot_pscr_bars(rt, tmp_path / "pscr.png"))
    assert_size(F.plot_pscr_bars([], tmp_path / "none.png"))
    with pytest.raises(ValueError, match="pscr_db.psm"):
        F.plot_pscr_bars([{"id": "i", "pscr_db": {"psm": float("nan")}}], tmp_path / "bad.png")


def test_footprint_outline_is_yawed_rectangle():
    t = TARGETS[1]  # box 0.3 x 0.15 m at yaw 30 deg
    verts = F._footprint_artist(t, edgecolor="w").get_verts()[:4]
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    corners = [(t.x + a * c - b * s, t.y + a * s + b * c) for a, b in ((-0.15, -0.075), (0.15, -0.075),
                                                                    (0.15, 0.075), (-0.15, 0.075))]
    np.testing.assert_allclose(np.array(verts), np.array(corners), atol=1e-9)
    hx, hy = t.footprint_half_extents()
    assert np.abs(verts[:, 0] - t.x).max() == pytest.approx(hx)
    assert np.abs(verts[:, 1] - t.y).max() == pytest.approx(hy)
    disk = F._footprint_artist(TARGETS[0], edgecolor="w")
    assert disk.radius == pytest.approx(0.055) and disk.center == (0.5, 0.8)


def test_to_db_is_normalised_and_clipped():
    mag = np.array([1.0, 0.1, 1e-3, 0.0])
    np.testing.assert_allclose(F._to_db(mag, 1.0, 30.0), [0.0, -20.0, -30.0, -30.0])
    np.testing.assert_allclose(F._to_db(mag, 0.0, 30.0), [-30.0] * 4)


def test_report_figures_are_fast(tmp_path):
    """A landmines-sized image slab (4.5 m x 12 m at 2 cm, 40 slices) stays within the time budget."""
    rng = np.random.default_rng(5)
    x, y, z = np.arange(0, 4.5, 0.02), np.arange(0, 12.0, 0.02), -np.arange(0, 0.4, 0.01)
    data = rng.random((x.size, y.size, z.size), dtype=np.float32)
    img = Image3D(x, y, z, data, np.ones((x.size, y.size), bool))
    targets = [Target(f"t{k}", "disk", 0.3 + 0.27 * k, 0.5 + 0.7 * k, 0.03 + 0.02 * (k % 8), diameter=0.1,
                      height=0.04, id=str(k)) for k in range(15)]
    t0 = time.perf_counter()
    F.plot_horizontal_cuts(img, targets, tmp_path / "h.png", area=(0, 4.5, 0, 12))
    t_h = time.perf_counter() - t0
    t0 = time.perf_counter()
    F.plot_vertical_cut(img, targets, tmp_path / "v.png")
    F.plot_detections([], targets, (0, 4.5, 0, 12), tmp_path / "d.png", image=img)
    t_vd = time.perf_counter() - t0
    assert_size(tmp_path / "h.png", hi=3000)
    assert t_h < 6.0 and t_vd < 6.0, (t_h, t_vd)  # generous for a shared 2-core machine (~1 s each alone)
