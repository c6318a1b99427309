"""Cross-check of the ray-based forward model (gprsar.forward) against gprMax FDTD on small scenes (slow).

Each module-scoped fixture runs its gprMax models once (single-threaded subprocesses, temporary directories,
nothing cached between sessions). The ray model is run at the FDTD's snapped antenna positions; its trace is
turned into a Hertzian dipole's far field (compare.dipole_field: -D^(1/2) in 2D, -d/dt in 3D) before waveform
comparisons, and the FDTD direct wave (and, for targets, the background) is removed by subtracting a reference
run. The short metal pipe is also solved exactly by boundary elements (gprsar/fdtd/bem_reference.py,
bempp-cl), which checks the FDTD reference itself on a curved, stair-cased target. Tolerances are those of
GitHub issue 4 ("Cross-check against FDTD"); the measured figures are printed (run with -s to see them) and
documented in gprsar/fdtd/README.md.
"""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import h5py
import numpy as np
import pytest

from gprsar.config.scene_schema import load_scene_file
from gprsar.fdtd.bem_reference import dipole_scattered_field, pec_cylinder_grid, plane_wave_backscatter, sphere_grid
from gprsar.fdtd.compare import (amplitude_ratio_db, dipole_field, hyperbola_misfit, pick_envelope_peak, polarity,
                                 reference_pulse, resample, waveform_correlation, windowed)
from gprsar.fdtd.gprmax_models import (FdtdSettings, build_model, free_space, run_model, run_models,
                                      without_targets)
from gprsar.forward.antenna import VivaldiPattern
from gprsar.forward.sphere_series import backscatter_cross_section
from gprsar.forward.synthesize import synthesize
from gprsar.forward.waveforms import ricker_gprmax
from gprsar.scene import C0, MU0, SoilLayer, Target

pytestmark = pytest.mark.slow
# the 2 mm pipe models (pipe3d: four gprMax runs of up to 900 s, two at a time, ~330 s on an idle 2-core machine)
# outlast the suite's 600 s per-test limit when the machine is shared; setup is inside the marked test's limit
PIPE3D_TIMEOUT_S = 2400

EXAMPLES = Path(__file__).resolve().parents[1] / "scenarios" / "examples"
NS = 1e-9
H2 = 0.25  # antenna height of the 2D A-scan models [m]
SEP = 0.04  # TX-RX offset along y [m]
EXT2 = (-0.30, 0.30, -0.25, 0.31)  # 2D extent (y0, y1, z0, z1) [m]
ST2 = FdtdSettings(dx=0.002, pml_cells=15, time_window=5.0e-9, fc=1.5e9, dims=2)
T_SPEC = 0.05 * NS  # specular arrival-time tolerance [s]
MEASURED: dict[str, float] = {}
# gprMax's x-directed Hertzian dipole: E-plane (x-z) pattern cos(theta) (q_E = 1 at a 45 deg half-power width),
# H-plane (y-z, the 2D models' plane) nearly uniform. The radar's Vivaldi beam would weight the rays differently.
DIPOLE_LIKE = VivaldiPattern(hp_e=math.radians(45.0), hp_h=math.radians(80.0), taper_start=math.radians(75.0),
                             theta_max=math.radians(85.0))


def scene_file(name: str):
    """(Scene, RadarConfig) of scenarios/examples/NAME.toml."""
    return load_scene_file(EXAMPLES / f"{name}.toml")


def ray_trace(scene, radar, tx: np.ndarray, rx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t [s], trace) of the ray model for one TX/RX pair, with a Hertzian-dipole-like beam."""
    res = synthesize(scene, radar, None, tx[None, :], rx[None, :], None, seed=0, pattern=DIPOLE_LIKE)
    return res.t, res.samples[0].astype(np.float64)


def note(key: str, value: float) -> None:
    """Record and print one measured figure."""
    MEASURED[key] = value
    print(f"FDTD-CHECK {key} = {value:.6g}")


def echo_window(t_centre: float, before: float = 0.6 * NS, after: float = 0.6 * NS) -> tuple[float, float]:
    """Picking window [s] around an expected echo peak time [s]."""
    return (t_centre - before, t_centre + after)


def chi(fc: float) -> float:
    """gprMax Ricker peak delay sqrt(2)/fc [s]."""
    return math.sqrt(2.0) / fc


# ---------------------------------------------------------------- 2D A-scans: half-space, two layers, plastic bar
@pytest.fixture(scope="module")
def ascans2d():
    """gprMax 2D A-scans (t, echo) at the common geometry, direct wave removed, and the ray model's traces."""
    hs, radar = scene_file("fdtd_halfspace")
    two, _ = scene_file("fdtd_two_layer")
    plastic, _ = scene_file("fdtd_plastic_slab")
    two_lossless = replace(two, layers=tuple(replace(lay, sigma=0.0) for lay in two.layers))
    tx0, rx0 = np.array([0.0, -SEP / 2, H2]), np.array([0.0, SEP / 2, H2])
    scenes = {"free": (free_space(hs), False), "halfspace": (hs, False), "pec": (hs, True),
              "two_layer": (two, False), "two_layer_lossless": (two_lossless, False), "plastic": (plastic, False)}
    fd, wall = {}, {}
    for key, (sc, pec) in scenes.items():
        m = build_model(sc, tx0, rx0, EXT2, ST2, pec_ground=pec, title=key)
        r = run_model(m)
        fd[key], wall[key] = r, r.wall_s
        tx, rx = m.tx_enu, m.rx_enu
    t = radar.t0 + radar.dt * np.arange(radar.n_samples)
    free = fd["free"]
    echo = {k: resample(v.t, v.trace - free.trace, t) for k, v in fd.items() if k != "free"}
    echo["plastic_only"] = resample(fd["plastic"].t, fd["plastic"].trace - fd["halfspace"].trace, t)
    ray = {"halfspace": ray_trace(hs, radar, tx, rx)[1],
           "pec": ray_trace(replace(hs, layers=(SoilLayer(eps_r=1e8, sigma=0.0),)), radar, tx, rx)[1],
           "two_layer": ray_trace(two, radar, tx, rx)[1],
           "two_layer_lossless": ray_trace(two_lossless, radar, tx, rx)[1],
           "plastic": ray_trace(plastic, radar, tx, rx)[1]}
    ray["plastic_only"] = ray["plastic"] - ray["halfspace"]
    rayf = {k: dipole_field(v, radar.dt, 2) for k, v in ray.items()}
    note("runtime_2d_ascans_s", sum(wall.values()))
    return dict(t=t, dt=radar.dt, fdtd=echo, ray=ray, rayf=rayf, tx=tx, rx=rx, fc=radar.ricker_fc,
                two=two, plastic=plastic)


def _surface_time(d: dict) -> float:
    half = 0.5 * np.linalg.norm(d["rx"][:2] - d["tx"][:2])
    return 2.0 * math.hypot(d["tx"][2], half) / C0 + chi(d["fc"])


def test_halfspace_surface_echo_time_and_polarity(ascans2d):
    d = ascans2d
    w = echo_window(_surface_time(d))
    t_f, _ = pick_envelope_peak(d["t"], d["fdtd"]["halfspace"], w)
    t_r, _ = pick_envelope_peak(d["t"], d["rayf"]["halfspace"], w)
    note("halfspace_surface_time_diff_ns", (t_r - t_f) / NS)
    assert abs(t_r - t_f) <= T_SPEC
    fw, rw = windowed(d["t"], d["fdtd"]["halfspace"], w), windowed(d["t"], d["rayf"]["halfspace"], w)
    assert polarity(fw, reference_pulse(d["t"], t_f, d["fc"], 2)) == -1
    assert polarity(windowed(d["t"], d["ray"]["halfspace"], w), reference_pulse(d["t"], t_r, d["fc"])) == -1
    corr = waveform_correlation(fw, rw, d["dt"], 0.1 * NS)
    note("halfspace_surface_correlation", corr)
    assert corr >= 0.95


def test_cli_surface_echo_time_matches_fdtd(ascans2d, tmp_path):
    """The forward model's CLI (default Vivaldi beam) gives the same surface echo time as gprMax."""
    d = ascans2d
    pairs = tmp_path / "pairs.csv"
    pairs.write_text("tx_x,tx_y,tx_z,rx_x,rx_y,rx_z\n" + ",".join(f"{v:.9f}" for v in (*d["tx"], *d["rx"])) + "\n")
    out = tmp_path / "traces.npz"
    proc = subprocess.run([sys.executable, "-m", "gprsar.forward", "--scene", str(EXAMPLES / "fdtd_halfspace.toml"),
                           "--antennas", str(pairs), "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    z = np.load(out)
    t_cli = np.asarray(z["t"], dtype=np.float64)
    y = dipole_field(np.asarray(z["traces"][0], dtype=np.float64), float(t_cli[1] - t_cli[0]), 2)
    w = echo_window(_surface_time(d))
    t_f, _ = pick_envelope_peak(d["t"], d["fdtd"]["halfspace"], w)
    t_r, _ = pick_envelope_peak(t_cli, y, w)
    note("cli_surface_time_diff_ns", (t_r - t_f) / NS)
    assert abs(t_r - t_f) <= T_SPEC


def test_halfspace_reflection_coefficient(ascans2d):
    d = ascans2d
    w = echo_window(_surface_time(d))
    g_f = pick_envelope_peak(d["t"], d["fdtd"]["halfspace"], w)[1] / pick_envelope_peak(d["t"], d["fdtd"]["pec"], w)[1]
    g_r = pick_envelope_peak(d["t"], d["rayf"]["halfspace"], w)[1] / pick_envelope_peak(d["t"], d["rayf"]["pec"], w)[1]
    note("halfspace_gamma_fdtd", g_f)
    note("halfspace_gamma_ray", g_r)
    note("halfspace_gamma_diff_db", amplitude_ratio_db(g_r, g_f))
    assert abs(amplitude_ratio_db(g_r, g_f)) <= 0.5
    assert abs(amplitude_ratio_db(g_f, 1.0 / 3.0)) <= 0.5  # FDTD itself reproduces the exact -1/3


def _two_layer_times(d: dict) -> tuple[float, float]:
    lay = d["two"].layers[0]
    t_s = _surface_time(d)
    return t_s, t_s + 2.0 * lay.thickness * math.sqrt(lay.eps_r) / C0  # near-normal incidence


def test_two_layer_echo_times(ascans2d):
    d = ascans2d
    ts, ti = _two_layer_times(d)
    for name, tc in (("surface", ts), ("interface", ti)):
        w = echo_window(tc, 0.5 * NS, 0.5 * NS)
        t_f, _ = pick_envelope_peak(d["t"], d["fdtd"]["two_layer"], w)
        t_r, _ = pick_envelope_peak(d["t"], d["rayf"]["two_layer"], w)
        note(f"two_layer_{name}_time_diff_ns", (t_r - t_f) / NS)
        assert abs(t_r - t_f) <= T_SPEC


def test_two_layer_amplitude_ratio_and_waveform(ascans2d):
    d = ascans2d
    ts, ti = _two_layer_times(d)
    ws, wi = echo_window(ts, 0.5 * NS, 0.5 * NS), echo_window(ti, 0.5 * NS, 0.5 * NS)
    lay = d["two"].layers[0]
    h = d["tx"][2]
    # 2D line-source spreading 1/sqrt(L) instead of the ray model's 1/L (L the paraxial lengths 2h, 2(h + d/n))
    corr_2d = math.sqrt((h + lay.thickness / math.sqrt(lay.eps_r)) / h)
    for key in ("two_layer", "two_layer_lossless"):
        r_f = pick_envelope_peak(d["t"], d["fdtd"][key], wi)[1] / pick_envelope_peak(d["t"], d["fdtd"][key], ws)[1]
        r_r = corr_2d * pick_envelope_peak(d["t"], d["rayf"][key], wi)[1] / pick_envelope_peak(d["t"], d["rayf"][key], ws)[1]
        note(f"{key}_interface_over_surface_fdtd_db", 20 * math.log10(r_f))
        note(f"{key}_interface_over_surface_diff_db", amplitude_ratio_db(r_r, r_f))
        assert abs(amplitude_ratio_db(r_r, r_f)) <= 0.5
    fw, rw = windowed(d["t"], d["fdtd"]["two_layer"], wi), windowed(d["t"], d["rayf"]["two_layer"], wi)
    corr = waveform_correlation(fw, rw, d["dt"], 0.1 * NS)
    note("two_layer_interface_correlation", corr)
    assert corr >= 0.95
    # interface eps 4 -> 9: Gamma = -0.2, the same polarity as the surface echo
    t_f, t_r = pick_envelope_peak(d["t"], fw, wi)[0], pick_envelope_peak(d["t"], rw, wi)[0]
    assert polarity(fw, reference_pulse(d["t"], t_f, d["fc"], 2)) == -1
    assert polarity(windowed(d["t"], d["ray"]["two_layer"], wi), reference_pulse(d["t"], t_r, d["fc"])) == -1


def test_two_layer_attenuation(ascans2d):
    d = ascans2d
    _, ti = _two_layer_times(d)
    wi = echo_window(ti, 0.5 * NS, 0.5 * NS)
    lay = d["two"].layers[0]
    path = 2.0 * lay.thickness  # two-way vertical path in the lossy layer [m]

    def alpha(ech: dict) -> float:
        a_loss = pick_envelope_peak(d["t"], ech["two_layer"], wi)[1]
        a_free = pick_envelope_peak(d["t"], ech["two_layer_lossless"], wi)[1]
        return -math.log(a_loss / a_free) / path

    a_f, a_r = alpha(d["fdtd"]), alpha(d["rayf"])
    eta0 = math.sqrt(MU0 / (8.8541878128e-12))
    note("two_layer_alpha_fdtd_np_per_m", a_f)
    note("two_layer_alpha_ray_np_per_m", a_r)
    note("two_layer_alpha_lowloss_np_per_m", lay.sigma * eta0 / (2 * math.sqrt(lay.eps_r)))
    note("two_layer_alpha_rel_diff", a_r / a_f - 1.0)
    assert abs(a_r / a_f - 1.0) <= 0.05


def test_plastic_top_echo_polarity(ascans2d):
    d = ascans2d
    tg = d["plastic"].targets[0]
    n = math.sqrt(d["plastic"].layers[0].eps_r)
    t_top = _surface_time(d) + 2 * tg.depth * n / C0
    w = echo_window(t_top, 0.35 * NS, 0.3 * NS)
    fw, rw = windowed(d["t"], d["fdtd"]["plastic_only"], w), windowed(d["t"], d["rayf"]["plastic_only"], w)
    t_f, _ = pick_envelope_peak(d["t"], d["fdtd"]["plastic_only"], w)
    t_r, _ = pick_envelope_peak(d["t"], d["rayf"]["plastic_only"], w)
    pol_f = polarity(fw, reference_pulse(d["t"], t_f, d["fc"], 2))
    pol_r = polarity(windowed(d["t"], d["ray"]["plastic_only"], w), reference_pulse(d["t"], t_r, d["fc"]))
    note("plastic_top_polarity_fdtd", pol_f)
    note("plastic_top_polarity_ray", pol_r)
    note("plastic_top_time_diff_ns", (t_r - t_f) / NS)
    corr = waveform_correlation(fw, rw, d["dt"], 0.1 * NS)
    note("plastic_top_correlation", corr)
    assert pol_f == 1 and pol_r == 1
    assert corr >= 0.9


# ---------------------------------------------------------------- 2D B-scan over a buried metal rod
BSCAN_H = 0.15
BSCAN_OFFSETS = np.round(np.arange(-0.10, 0.1001, 0.02), 6)  # rod position relative to the antenna midpoint [m]
EXT_B = (-0.25, 0.25, -0.26, 0.21)
THIN_ROD_DIAMETER = 0.04  # [m]
ST_B = FdtdSettings(dx=0.002, pml_cells=15, time_window=4.5e-9, fc=1.5e9, dims=2)


@pytest.fixture(scope="module")
def bscan():
    """Rod echoes (FDTD minus the rod-free run; ray model) for antennas fixed and the rod moved along y."""
    sc, radar = scene_file("fdtd_metal_cylinder")
    rod = sc.targets[0]
    tx0, rx0 = np.array([0.0, -SEP / 2, BSCAN_H]), np.array([0.0, SEP / 2, BSCAN_H])
    ref_model = build_model(without_targets(sc), tx0, rx0, EXT_B, ST_B, title="bscan reference")
    thin = replace(sc, targets=(replace(rod, diameter=THIN_ROD_DIAMETER),))  # 4 cm, ka ~ 1.5: resonance region
    models = {"ref": ref_model, "thin": build_model(thin, tx0, rx0, EXT_B, ST_B, title="thin rod")}
    models.update({float(off): build_model(replace(sc, targets=(replace(rod, y=float(off)),)), tx0, rx0, EXT_B, ST_B,
                                           title=f"rod at {off}") for off in BSCAN_OFFSETS})
    runs = run_models(models)
    ref = runs["ref"]
    wall = sum(r.wall_s for r in runs.values())
    tx, rx = ref_model.tx_enu, ref_model.rx_enu
    t = radar.t0 + radar.dt * np.arange(radar.n_samples)
    fd, ry = [], []
    for off in BSCAN_OFFSETS:
        r = runs[float(off)]
        fd.append(resample(r.t, r.trace - ref.trace, t))
        # the ray model moves the antennas instead (same relative geometry)
        txo, rxo = tx - [0.0, off, 0.0], rx - [0.0, off, 0.0]
        ry.append(ray_trace(sc, radar, txo, rxo)[1] - ray_trace(without_targets(sc), radar, txo, rxo)[1])
    # the thin rod at the apex, against the same reference run
    thin_f = resample(runs["thin"].t, runs["thin"].trace - ref.trace, t)
    thin_r = ray_trace(thin, radar, tx, rx)[1] - ray_trace(without_targets(sc), radar, tx, rx)[1]
    note("runtime_2d_bscan_s", wall)
    rayf = [dipole_field(y, radar.dt, 2) for y in ry]
    return dict(t=t, dt=radar.dt, fdtd=fd, ray=ry, rayf=rayf, sc=sc, fc=radar.ricker_fc, tx=tx, rx=rx,
                thin_fdtd=thin_f, thin_rayf=dipole_field(thin_r, radar.dt, 2))


def test_bscan_hyperbola_apex_and_shape(bscan):
    d = bscan
    sc = d["sc"]
    n = math.sqrt(sc.layers[0].eps_r)
    t_apex = _surface_time(dict(tx=d["tx"], rx=d["rx"], fc=d["fc"])) + 2 * sc.targets[0].depth * n / C0
    t_f, t_r = [], []
    for yf, yr in zip(d["fdtd"], d["rayf"]):
        w = (t_apex - 0.5 * NS, t_apex + 1.2 * NS)
        t_f.append(pick_envelope_peak(d["t"], yf, w)[0])
        t_r.append(pick_envelope_peak(d["t"], yr, w)[0])
    apex, shape_rms, raw_rms = hyperbola_misfit(np.array(t_f), np.array(t_r))
    note("bscan_apex_diff_ns", apex / NS)
    note("bscan_shape_rms_ns", shape_rms / NS)
    note("bscan_raw_rms_ns", raw_rms / NS)
    note("bscan_max_abs_diff_ns", float(np.max(np.abs(np.array(t_r) - np.array(t_f)))) / NS)
    assert abs(apex) <= T_SPEC
    assert shape_rms <= 0.03 * NS
    assert raw_rms <= 0.05 * NS


def test_bscan_metal_polarity_and_waveform(bscan):
    d = bscan
    i = int(np.argmin(np.abs(BSCAN_OFFSETS)))
    sc = d["sc"]
    n = math.sqrt(sc.layers[0].eps_r)
    t_apex = _surface_time(dict(tx=d["tx"], rx=d["rx"], fc=d["fc"])) + 2 * sc.targets[0].depth * n / C0
    w = echo_window(t_apex, 0.4 * NS, 0.4 * NS)
    fw, rw = windowed(d["t"], d["fdtd"][i], w), windowed(d["t"], d["rayf"][i], w)
    t_f, t_r = pick_envelope_peak(d["t"], fw, w)[0], pick_envelope_peak(d["t"], rw, w)[0]
    assert polarity(fw, reference_pulse(d["t"], t_f, d["fc"], 2)) == -1
    assert polarity(windowed(d["t"], d["ray"][i], w), reference_pulse(d["t"], t_r, d["fc"])) == -1
    corr = waveform_correlation(fw, rw, d["dt"], 0.1 * NS)
    note("bscan_apex_correlation", corr)
    assert corr >= 0.9


# ---------------------------------------------------------------- 3D: half-space with a small metal disk
H3 = 0.20
EXT3 = (-0.16, 0.16, -0.16, 0.16, -0.16, 0.24)
ST3 = FdtdSettings(dx=0.004, pml_cells=10, time_window=4.5e-9, fc=1.2e9, dims=3)
# the short pipe along the dipole is checked on 2 mm cells: on 4 mm cells (10 across its radius, ~15 per soil
# wavelength at 2.5 GHz) gprMax overestimates its echo by ~0.4 dB (measured: pipe/surface ratio 0.36 dB
# higher than at 2 mm; in free space 0.55 dB above the exact BEM solution at 2 GHz, 0.35 dB at 2 mm)
ST3_FINE = replace(ST3, dx=0.002)
LYING_DIAMETER, LYING_LENGTH, LYING_DEPTH = 0.08, 0.20, 0.06  # short metal pipe along x in the 3D model [m]


def _echoes_3d(sc, radar, targets: dict, settings: FdtdSettings, timeout_s: float) -> dict:
    """3D gprMax and ray echoes of `targets` {key: scene} over the half-space of `sc`, at the common geometry.

    Runs free space, the target-free half-space and every target scene (two at a time); the surface echo is
    half-space minus free space, a target's echo its run minus the reference run of its own target-free scene
    (the half-space, or free space for a target in air), on both sides. Ray traces (1/m) are also given as the
    3D Hertzian dipole's field, E = -mu0 dx / (4 pi) dI/dt / r (V/m, absolute): `rayf`.
    """
    tx0, rx0 = np.array([0.0, -SEP / 2, H3]), np.array([0.0, SEP / 2, H3])
    refs = {"free": free_space(sc), "halfspace": without_targets(sc)}
    background = {}
    for key, s in targets.items():
        matches = [r for r, ref in refs.items() if ref == without_targets(s)]
        if not matches:
            raise ValueError(f"target scene {key!r} has no reference run (its soil differs from the half-space's)")
        background[key] = matches[0]
    models = {key: build_model(s, tx0, rx0, EXT3, settings, title=str(key)) for key, s in {**refs, **targets}.items()}
    runs = run_models(models, timeout_s=timeout_s)
    tx, rx = models["free"].tx_enu, models["free"].rx_enu
    t = radar.t0 + radar.dt * np.arange(radar.n_samples)
    fd = {"surface": resample(runs["free"].t, runs["halfspace"].trace - runs["free"].trace, t)}
    fd.update({k: resample(runs["free"].t, runs[k].trace - runs[bg].trace, t) for k, bg in background.items()})
    ref_ray = {k: ray_trace(ref, radar, tx, rx)[1] for k, ref in refs.items()}
    ray = {"surface": ref_ray["halfspace"]}  # no coupling: the ray model's half-space trace is its surface echo
    ray.update({k: ray_trace(targets[k], radar, tx, rx)[1] - ref_ray[bg] for k, bg in background.items()})
    rayf = {k: MU0 * settings.dx / (4 * math.pi) * dipole_field(v, radar.dt, 3) for k, v in ray.items()}
    return dict(t=t, dt=radar.dt, fdtd=fd, ray=ray, rayf=rayf, sc=sc, fc=radar.ricker_fc, tx=tx, rx=rx,
                wall_s=sum(r.wall_s for r in runs.values()))


@pytest.fixture(scope="module")
def model3d():
    """3D echoes on 4 mm cells: surface, small disk, sphere, the short pipe across the dipole (TE)."""
    sc, radar = scene_file("fdtd_3d_disk")
    sphere, _ = scene_file("fdtd_3d_sphere")
    pipe_te = replace(sc, targets=(Target("pipe", "cylinder", 0.0, 0.0, LYING_DEPTH, diameter=LYING_DIAMETER,
                                          length=LYING_LENGTH, yaw_deg=90.0),))  # across the dipole: TE
    d = _echoes_3d(sc, radar, {"disk": sc, "sphere": sphere, "pipe_te": pipe_te}, ST3, timeout_s=400)
    note("runtime_3d_s", d["wall_s"])
    return dict(d, sphere=sphere)


@pytest.fixture(scope="module")
def pipe3d():
    """The short pipe along the dipole (TM) on 2 mm cells: in the soil and in free space, with their backgrounds."""
    sc, radar = scene_file("fdtd_3d_disk")
    pipe = replace(sc, targets=(Target("pipe", "cylinder", 0.0, 0.0, LYING_DEPTH, diameter=LYING_DIAMETER,
                                       length=LYING_LENGTH),))
    pipe_air = replace(pipe, layers=(SoilLayer(eps_r=1.0, sigma=0.0),))  # the same pipe in free space
    d = _echoes_3d(sc, radar, {"pipe": pipe, "pipe_air": pipe_air}, ST3_FINE, timeout_s=900)
    note("runtime_3d_pipe_2mm_s", d["wall_s"])
    return dict(d, pipe_air=pipe_air)


def test_3d_surface_echo_absolute_amplitude(model3d):
    d = model3d
    w = echo_window(_surface_time(d), 0.7 * NS, 0.7 * NS)
    t_f, a_f = pick_envelope_peak(d["t"], d["fdtd"]["surface"], w)
    t_r, a_r = pick_envelope_peak(d["t"], d["rayf"]["surface"], w)
    note("3d_surface_time_diff_ns", (t_r - t_f) / NS)
    note("3d_surface_amplitude_diff_db", amplitude_ratio_db(a_r, a_f))
    corr = waveform_correlation(windowed(d["t"], d["fdtd"]["surface"], w), windowed(d["t"], d["rayf"]["surface"], w),
                                d["dt"], 0.1 * NS)
    note("3d_surface_correlation", corr)
    assert abs(t_r - t_f) <= T_SPEC
    assert abs(amplitude_ratio_db(a_r, a_f)) <= 0.5
    assert corr >= 0.95


def test_3d_disk_echo(model3d):
    d = model3d
    tg = d["sc"].targets[0]
    n = math.sqrt(d["sc"].layers[0].eps_r)
    ws = echo_window(_surface_time(d), 0.7 * NS, 0.7 * NS)
    wd = echo_window(_surface_time(d) + 2 * tg.depth * n / C0, 0.6 * NS, 0.8 * NS)
    ratio_f = pick_envelope_peak(d["t"], d["fdtd"]["disk"], wd)[1] / pick_envelope_peak(d["t"], d["fdtd"]["surface"], ws)[1]
    ratio_r = pick_envelope_peak(d["t"], d["rayf"]["disk"], wd)[1] / pick_envelope_peak(d["t"], d["rayf"]["surface"], ws)[1]
    t_f, _ = pick_envelope_peak(d["t"], d["fdtd"]["disk"], wd)
    t_r, _ = pick_envelope_peak(d["t"], d["rayf"]["disk"], wd)
    fw, rw = windowed(d["t"], d["fdtd"]["disk"], wd), windowed(d["t"], d["rayf"]["disk"], wd)
    corr = waveform_correlation(fw, rw, d["dt"], 0.1 * NS)
    note("3d_disk_over_surface_fdtd_db", 20 * math.log10(ratio_f))
    note("3d_disk_over_surface_diff_db", amplitude_ratio_db(ratio_r, ratio_f))
    note("3d_disk_time_diff_ns", (t_r - t_f) / NS)
    note("3d_disk_correlation", corr)
    # a disk this small (ka ~ 2.5) echoes Gamma * dp/dt (physical optics of a small plate, in both models): its
    # polarity is that of the echo against the time derivative of the aligned pulse
    ref_f = np.gradient(reference_pulse(d["t"], t_f, d["fc"], 3), d["dt"])
    ref_r = np.gradient(reference_pulse(d["t"], t_r, d["fc"]), d["dt"])
    assert polarity(fw, ref_f) == -1
    assert polarity(windowed(d["t"], d["ray"]["disk"], wd), ref_r) == -1
    assert abs(amplitude_ratio_db(ratio_r, ratio_f)) <= 1.5
    assert abs(t_r - t_f) <= T_SPEC
    assert corr >= 0.9


def test_thin_rod_apex_time(bscan):
    """Thin metal rod (4 cm, ka ~ 1.5): the exact cylinder series (cylinder_series.py) puts the apex right."""
    d = bscan
    sc = d["sc"]
    n = math.sqrt(sc.layers[0].eps_r)
    t_apex = _surface_time(dict(tx=d["tx"], rx=d["rx"], fc=d["fc"])) + 2 * sc.targets[0].depth * n / C0
    w = (t_apex - 0.5 * NS, t_apex + 1.2 * NS)
    t_f = pick_envelope_peak(d["t"], d["thin_fdtd"], w)[0]
    t_r = pick_envelope_peak(d["t"], d["thin_rayf"], w)[0]
    note("thin_rod_apex_diff_ns", (t_r - t_f) / NS)
    assert abs(t_r - t_f) <= T_SPEC


def _target_3d(d: dict, key: str, depth: float) -> dict:
    """Target/surface echo ratio (FDTD, ray), arrival times, correlation and polarities of one 3D target."""
    n = math.sqrt(d["sc"].layers[0].eps_r)
    ws = echo_window(_surface_time(d), 0.7 * NS, 0.7 * NS)
    wb = echo_window(_surface_time(d) + 2 * depth * n / C0, 0.6 * NS, 0.8 * NS)
    a_s_f = pick_envelope_peak(d["t"], d["fdtd"]["surface"], ws)[1]
    a_s_r = pick_envelope_peak(d["t"], d["rayf"]["surface"], ws)[1]
    t_f, a_f = pick_envelope_peak(d["t"], d["fdtd"][key], wb)
    t_r, a_r = pick_envelope_peak(d["t"], d["rayf"][key], wb)
    fw, rw = windowed(d["t"], d["fdtd"][key], wb), windowed(d["t"], d["rayf"][key], wb)
    out = dict(ratio_fdtd_db=amplitude_ratio_db(a_f, a_s_f), diff_db=amplitude_ratio_db(a_r / a_s_r, a_f / a_s_f),
               dt=t_r - t_f, corr=waveform_correlation(fw, rw, d["dt"], 0.1 * NS),
               pol_f=polarity(fw, reference_pulse(d["t"], t_f, d["fc"], 3)),
               pol_r=polarity(windowed(d["t"], d["ray"][key], wb), reference_pulse(d["t"], t_r, d["fc"])))
    note(f"3d_{key}_over_surface_fdtd_db", out["ratio_fdtd_db"])
    note(f"3d_{key}_over_surface_diff_db", out["diff_db"])
    note(f"3d_{key}_time_diff_ns", out["dt"] / NS)
    note(f"3d_{key}_correlation", out["corr"])
    return out


def _assert_target_3d(r: dict) -> None:
    """Issue 4's tolerances for a 3D target echo: polarity, arrival time, correlation, amplitude (1.5 dB)."""
    assert r["pol_f"] == -1 and r["pol_r"] == -1
    assert abs(r["dt"]) <= T_SPEC
    assert r["corr"] >= 0.9
    assert abs(r["diff_db"]) <= 1.5


def test_3d_sphere_echo(model3d):
    r = _target_3d(model3d, "sphere", model3d["sphere"].targets[0].depth)
    _assert_target_3d(r)


def test_3d_lying_pipe_te_echo(model3d):
    """The same short pipe across the dipole (E across its axis, TE): within the tolerance."""
    r = _target_3d(model3d, "pipe_te", LYING_DEPTH)
    _assert_target_3d(r)


@pytest.mark.timeout(PIPE3D_TIMEOUT_S)
def test_3d_lying_pipe_echo(pipe3d):
    """The short pipe along the dipole (E along its axis, TM), 2 mm cells: within the tolerance.

    The ray model is ~1 dB weak here (physical optics along the axis x the infinite-cylinder series misses the
    near-field finite-length response; the BEM test below measures it in free space); see gprsar/fdtd/README.md.
    """
    r = _target_3d(pipe3d, "pipe", LYING_DEPTH)
    _assert_target_3d(r)


# ---------------------------------------------------------------- 3D: gprMax's PMN voxel model, 2 mm cells
PMN_DEPTH = 0.03  # top of the mine below the surface [m]


def landmine_model(name: str) -> Path:
    """gprMax's voxel landmine model NAME at 2 mm (toolboxes/LandmineModels of the pinned gprMax)."""
    import gprMax

    return Path(gprMax.__file__).resolve().parent / "toolboxes" / "LandmineModels" / f"{name}_2x2x2.h5"


@pytest.fixture(scope="module")
def pmn3d(tmp_path_factory):
    """The PMN voxel model (and the same without its metal parts) top 3 cm deep in the half-space of
    fdtd_3d_disk.toml, against the ray model's layered disk of it (gprsar.fdtd.voxel_layers), on 2 mm cells."""
    from gprsar.fdtd.voxel_layers import voxel_interior, with_material_replaced

    sc, radar = scene_file("fdtd_3d_disk")
    half = without_targets(sc)
    geo = landmine_model("PMN")
    nometal = with_material_replaced(geo, tmp_path_factory.mktemp("pmn"), "pec", "rubber")
    with h5py.File(geo, "r") as f:
        ext = np.array(f["data"].shape) * ST3_FINE.dx
    corner = (-ext[0] / 2, -ext[1] / 2, -PMN_DEPTH - ext[2])  # the array's top slice is the mine's top
    tx0, rx0 = np.array([0.0, -SEP / 2, H3]), np.array([0.0, SEP / 2, H3])
    models = {"free": build_model(free_space(sc), tx0, rx0, EXT3, ST3_FINE, title="free"),
              "halfspace": build_model(half, tx0, rx0, EXT3, ST3_FINE, title="halfspace"),
              "pmn": build_model(half, tx0, rx0, EXT3, ST3_FINE, title="pmn", voxels=((geo, corner),)),
              "pmn_nometal": build_model(half, tx0, rx0, EXT3, ST3_FINE, title="pmn", voxels=((nometal, corner),))}
    runs = run_models(models, timeout_s=1800)
    note("runtime_3d_pmn_2mm_s", sum(r.wall_s for r in runs.values()))
    tx, rx = models["free"].tx_enu, models["free"].rx_enu
    t = radar.t0 + radar.dt * np.arange(radar.n_samples)
    fd = {"surface": resample(runs["free"].t, runs["halfspace"].trace - runs["free"].trace, t)}
    fd.update({k: resample(runs["free"].t, runs[k].trace - runs["halfspace"].trace, t) for k in ("pmn", "pmn_nometal")})
    v = voxel_interior(geo)
    layered = Target("pmn", "disk", 0.0, 0.0, PMN_DEPTH, material="dielectric", eps_r=v.layers[0][1],
                     diameter=v.diameter, height=v.height, interior=v.layers)
    plain = replace(layered, eps_r=3.0, interior=())  # the homogeneous plastic disk the scenarios had
    ref = ray_trace(half, radar, tx, rx)[1]
    ray = {"surface": ref, "pmn_nometal": ray_trace(replace(half, targets=(layered,)), radar, tx, rx)[1] - ref,
           "plain": ray_trace(replace(half, targets=(plain,)), radar, tx, rx)[1] - ref}
    rayf = {k: MU0 * ST3_FINE.dx / (4 * math.pi) * dipole_field(y, radar.dt, 3) for k, y in ray.items()}
    return dict(t=t, dt=radar.dt, fdtd=fd, ray=ray, rayf=rayf, sc=sc, fc=radar.ricker_fc, tx=tx, rx=rx, voxel=v)


@pytest.mark.timeout(PIPE3D_TIMEOUT_S)
def test_3d_pmn_layered_disk_matches_its_dielectric_structure(pmn3d):
    """The PMN's dielectric structure (rubber plate, 8 mm air gap, charge and case; its metal parts made rubber)
    against the layered disk the forward model makes of it: echo within 1.5 dB, the waveform alike. The
    whole PMN echoes stronger still: its metal band (a ring of 11.4 cm diameter, 8 mm tall, round the
    pressure plate) is not in the forward model (measured and noted, README)."""
    d = pmn3d
    n = math.sqrt(d["sc"].layers[0].eps_r)
    ws = echo_window(_surface_time(d), 0.7 * NS, 0.7 * NS)
    wb = echo_window(_surface_time(d) + 2 * PMN_DEPTH * n / C0, 0.6 * NS, 1.0 * NS)
    a_s_f = pick_envelope_peak(d["t"], d["fdtd"]["surface"], ws)[1]
    a_s_r = pick_envelope_peak(d["t"], d["rayf"]["surface"], ws)[1]
    out = {}
    for key in ("pmn", "pmn_nometal"):
        out[key] = amplitude_ratio_db(pick_envelope_peak(d["t"], d["fdtd"][key], wb)[1], a_s_f)
        note(f"3d_{key}_over_surface_fdtd_db", out[key])
    for key in ("pmn_nometal", "plain"):
        out[f"ray_{key}"] = amplitude_ratio_db(pick_envelope_peak(d["t"], d["rayf"][key], wb)[1], a_s_r)
        note(f"3d_ray_{key}_over_surface_db", out[f"ray_{key}"])
    fw, rw = windowed(d["t"], d["fdtd"]["pmn_nometal"], wb), windowed(d["t"], d["rayf"]["pmn_nometal"], wb)
    corr = waveform_correlation(fw, rw, d["dt"], 0.1 * NS)
    note("3d_pmn_nometal_correlation", corr)
    note("3d_pmn_metal_parts_db", out["pmn"] - out["pmn_nometal"])
    assert abs(out["ray_pmn_nometal"] - out["pmn_nometal"]) <= 1.5, out
    assert corr >= 0.9
    assert out["ray_pmn_nometal"] - out["ray_plain"] >= 3.0, out  # the air gap: the plain disk is far too weak


def test_bem_sphere_backscatter_matches_mie():
    """The boundary-element reference (bem_reference.py) against the Mie series of a PEC sphere (ka = 1)."""
    grid = sphere_grid(1.0, 3)  # 512 triangles
    f = C0 / (2 * math.pi)  # k = 1 /m, ka = 1
    F = plane_wave_backscatter(grid, f)
    err = 10 * math.log10(4 * math.pi * abs(F) ** 2 / math.pi / backscatter_cross_section(1.0, None))
    note("bem_sphere_vs_mie_db", err)
    assert abs(err) <= 0.3


BEM_FREQS = (1.0e9, 1.5e9, 2.0e9)


@pytest.mark.timeout(PIPE3D_TIMEOUT_S)
def test_bem_pipe_near_field_matches_fdtd(pipe3d):
    """Exact (EFIE) echo of the short pipe in free space, dipole at TX, E at RX, against gprMax per frequency.

    Shows that the FDTD reference (stair-cased 2 mm cells) is right for the pipe and measures the ray model's
    deficit on the same quantity (printed, not asserted: the ray model is held to the FDTD in the soil above).
    """
    d = pipe3d
    tg = d["pipe_air"].targets[0]
    r = tg.diameter / 2
    t, dt = d["t"], d["dt"]
    nfft = 16384
    fg = np.fft.rfftfreq(nfft, dt)
    src = np.fft.rfft(ricker_gprmax(t, d["fc"]), nfft)  # gprMax's source current [A]
    h_fdtd = np.fft.rfft(d["fdtd"]["pipe_air"], nfft) / src
    h_ray = np.fft.rfft(d["rayf"]["pipe_air"], nfft) / src
    for f in BEM_FREQS:
        grid = pec_cylinder_grid(r, tg.length, min(C0 / f / 10, r / 3), (tg.x, tg.y, -tg.depth - r), tg.yaw_deg)
        e = dipole_scattered_field(grid, f, d["tx"], d["rx"], dipole_length=ST3_FINE.dx)
        i = int(round(f / fg[1]))
        db_f, ph_f = 20 * math.log10(abs(h_fdtd[i] / e)), math.degrees(np.angle(h_fdtd[i] / e))
        note(f"bem_pipe_air_{f / 1e9:.1f}GHz_fdtd_over_bem_db", db_f)
        note(f"bem_pipe_air_{f / 1e9:.1f}GHz_fdtd_over_bem_deg", ph_f)
        note(f"bem_pipe_air_{f / 1e9:.1f}GHz_ray_over_bem_db", 20 * math.log10(abs(h_ray[i] / e)))
        note(f"bem_pipe_air_{f / 1e9:.1f}GHz_ray_over_bem_deg", math.degrees(np.angle(h_ray[i] / e)))
        assert abs(db_f) <= 0.5
        assert abs(ph_f) <= 5.0
