"""Numba kernels of gprsar.forward against slow pure-Python references; footprint restriction; bistatic legs."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq, minimize_scalar

import gprsar.forward.synthesis_setup as setup_mod
from gprsar.forward.antenna import VivaldiPattern
from gprsar.forward.kernels import build_grid_hash, subsurface_kernel, surface_facets_kernel
from gprsar.forward.layered_media import fresnel_reflection, fresnel_transmission
from gprsar.forward.synthesize import synthesize
from gprsar.frames import quat_to_matrix
from gprsar.radar.config import RadarConfig
from gprsar.scene import C0, Clutter, Scene, SoilLayer, Surface, Target

PAT = VivaldiPattern()
FE, FH, CMIN = PAT.tables()
T_START, DTF, NF = 5e-9, 12.5e-12, 2400


def _rotations(n, seed=0):
    rng = np.random.default_rng(seed)
    yaw = rng.uniform(-math.pi, math.pi, n)
    roll = rng.uniform(-0.1, 0.1, n)
    q = np.column_stack([np.cos(yaw / 2) * np.cos(roll / 2), np.cos(yaw / 2) * np.sin(roll / 2),
                         np.sin(yaw / 2) * np.sin(roll / 2), np.sin(yaw / 2) * np.cos(roll / 2)])
    return quat_to_matrix(q)


def _ref_deposit(row, tau, w):
    pos = (tau - T_START) / DTF
    if 0 <= pos < row.size - 1:
        i0 = int(pos)
        fr = pos - i0
        row[i0] += w * (1 - fr)
        row[i0 + 1] += w * fr


def _ref_leg(A, P, zif, R, n, tops, bots, alpha):
    """Obvious implementation of one refracted leg: brentq on Snell, explicit segment sums."""
    h, depth = A[2] - zif, zif - P[2]
    dh = P[:2] - A[:2]
    D = float(np.hypot(*dh))
    hdir = dh / D if D > 1e-12 else np.array([1.0, 0.0])
    segs = [(h, 1.0, 0.0)] + [(min(depth, b) - t, ni, ai) for t, b, ni, ai in zip(tops, bots, n, alpha) if depth > t]

    def X(q):
        return sum(s * (q / m) / math.sqrt(1 - (q / m) ** 2) for s, m, _ in segs)

    hi = D / math.hypot(D, h)
    if D < 1e-12:
        q = 0.0
    elif X(hi) - D <= 0:  # scatterer on the interface: the straight air ray
        q = hi
    else:
        q = brentq(lambda q: X(q) - D, 0.0, hi, xtol=1e-15, rtol=1e-15)
    tau = sum(m * s / math.sqrt(1 - (q / m) ** 2) for s, m, _ in segs) / C0
    loss = sum(a * s / math.sqrt(1 - (q / m) ** 2) for s, m, a in segs)
    e = 1e-7
    dXdq = (X(q + e) - X(max(q - e, 0))) / (q + e - max(q - e, 0))
    ca, ce, n_end = math.sqrt(1 - q * q), math.sqrt(1 - (q / segs[-1][1]) ** 2), segs[-1][1]
    L = dXdq if q < 1e-9 else math.sqrt(X(q) / q * dXdq * ca * ce)
    u_air = np.array([q * hdir[0], q * hdir[1], -ca])
    F = float(PAT.gain(R.T @ u_air))
    pol = R[:, 0]
    s_dir = np.array([-hdir[1], hdir[0], 0.0])
    ws = (pol[:2] @ s_dir[:2]) ** 2 / (pol[:2] @ pol[:2])
    Ts = Tp = 1.0
    for (_, ma, _), (_, mb, _) in zip(segs[:-1], segs[1:]):
        ts, tp = fresnel_transmission(ma, mb, math.sqrt(1 - (q / ma) ** 2))
        Ts, Tp = Ts * float(np.real(ts)), Tp * float(np.real(tp))
    T = ws * Ts + (1 - ws) * Tp
    se = q / n_end
    u_item = np.array([-se * hdir[0], -se * hdir[1], ce])
    return tau, L, F, T, loss, u_item, n_end * ce / ca


def _scene_arrays():
    n = np.array([2.0, 2.5])
    tops = np.array([0.0, 0.12])
    bots = np.array([0.12, np.inf])
    alpha = np.array([0.5, 1.5])
    return n, tops, bots, alpha


def _items():
    rng = np.random.default_rng(5)
    m = 40
    x = rng.uniform(-0.6, 0.6, m)
    y = rng.uniform(-0.6, 0.6, m)
    zif = rng.uniform(-0.02, 0.02, m)
    z = zif - rng.uniform(0.01, 0.3, m)
    kind = (rng.uniform(size=m) < 0.4).astype(np.int8)
    gx = np.where(kind == 0, rng.uniform(-0.3, 0.3, m), 0.0)
    gy = np.where(kind == 0, rng.uniform(-0.3, 0.3, m), 0.0)
    area = np.where(kind == 0, 4e-4, 0.0)
    amp = rng.uniform(-1, 1, m)
    xtau = rng.uniform(0, 1e-10, m)
    xloss = rng.uniform(0, 0.1, m)
    ang = rng.uniform(0, math.pi, m)
    rho = np.where(rng.uniform(size=m) < 0.5, 0.3, 1.0)
    spec = np.where((kind == 1) & (rng.uniform(size=m) < 0.5), 0.02, 0.0)
    return dict(x=x, y=y, z=z, zif=zif, gx=gx, gy=gy, area=area, amp=amp, xtau=xtau, xloss=xloss, kind=kind,
                ax=np.cos(ang), ay=np.sin(ang), rho=rho, spec=spec)


def _antennas(n_scan=5):
    rng = np.random.default_rng(9)
    c = np.column_stack([rng.uniform(-0.3, 0.3, n_scan), rng.uniform(-0.3, 0.3, n_scan), rng.uniform(1.2, 1.7, n_scan)])
    off = np.column_stack([rng.uniform(-0.25, 0.25, n_scan), rng.uniform(-0.25, 0.25, n_scan), np.zeros(n_scan)])
    return c - off, c + off, _rotations(n_scan)


def _run_subsurface(tx, rx, rot, it, r_tx, r_rx):
    n, tops, bots, alpha = _scene_arrays()
    cs, ci, hx0, hy0, hnx, hny = build_grid_hash(it["x"], it["y"], 0.25)
    sp = np.zeros((tx.shape[0], 1, NF))
    sd = np.zeros((tx.shape[0], 1, NF))
    subsurface_kernel(tx, rx, rot, r_tx, r_rx, it["x"], it["y"], it["z"], it["zif"], it["gx"], it["gy"], it["area"],
                      it["amp"], it["xtau"], it["xloss"], it["kind"], it["ax"], it["ay"], it["rho"], it["spec"],
                      cs, ci, hx0, hy0, 0.25, hnx, hny, n, tops, bots, alpha, FE, FH, CMIN, sp, sd, T_START, DTF,
                      1.0, 1.0)
    return sp[:, 0], sd[:, 0]


def test_subsurface_kernel_matches_python_reference():
    tx, rx, rot = _antennas()
    it = _items()
    sp, sd = _run_subsurface(tx, rx, rot, it, np.full(tx.shape[0], 50.0), np.full(tx.shape[0], 50.0))
    n, tops, bots, alpha = _scene_arrays()
    sp_r = np.zeros_like(sp)
    sd_r = np.zeros_like(sd)
    for s in range(tx.shape[0]):
        R = rot[s]
        for m in range(it["x"].size):
            P = np.array([it["x"][m], it["y"][m], it["z"][m]])
            zif = it["zif"][m]
            lt = _ref_leg(tx[s], P, zif, R, n, tops, bots, alpha)
            lr = _ref_leg(rx[s], P, zif, R, n, tops, bots, alpha)
            if lt[2] == 0 or lr[2] == 0:
                continue
            if it["spec"][m] > 0:
                b = lt[5] + lr[5]
                P = P + it["spec"][m] * b / np.linalg.norm(b)
                P[2] = min(P[2], zif)
                lt = _ref_leg(tx[s], P, zif, R, n, tops, bots, alpha)
                lr = _ref_leg(rx[s], P, zif, R, n, tops, bots, alpha)
            pol = 1.0
            if it["rho"][m] < 1:
                c2 = (R[0, 0] * it["ax"][m] + R[1, 0] * it["ay"][m]) ** 2 / (R[0, 0] ** 2 + R[1, 0] ** 2)
                pol = c2 + it["rho"][m] * (1 - c2)
            w = (it["amp"][m] * pol * lt[2] * lr[2] * lt[3] * lr[3] * lr[6]
                 * math.exp(-(lt[4] + lr[4] + it["xloss"][m])) / (lt[1] * lr[1]))
            tau = lt[0] + lr[0] + it["xtau"][m]
            if it["kind"][m] == 0:
                normal = np.array([-it["gx"][m], -it["gy"][m], 1.0])
                ob = 0.5 * normal @ (lt[5] + lr[5])
                if ob > 0:
                    _ref_deposit(sd_r[s], tau, w * it["area"][m] * ob / (2 * math.pi * C0))
            else:
                _ref_deposit(sp_r[s], tau, w)
    assert np.abs(sp_r).max() > 0 and np.abs(sd_r).max() > 0
    assert np.max(np.abs(sp - sp_r)) < 1e-4 * np.abs(sp_r).max()
    assert np.max(np.abs(sd - sd_r)) < 1e-4 * np.abs(sd_r).max()


def test_subsurface_footprint_restriction_changes_nothing():
    tx, rx, rot = _antennas()
    it = _items()
    tilt = np.arccos(np.clip(rot[:, 2, 2], -1, 1))
    th = PAT.theta_max + tilt.max()
    r_t = setup_mod.subsurface_radius(setup_mod.footprint_radius(tx[:, 2] + 0.02, tilt, 0.0, PAT.theta_max), 0.32,
                                      th, 2.0)
    r_r = setup_mod.subsurface_radius(setup_mod.footprint_radius(rx[:, 2] + 0.02, tilt, 0.0, PAT.theta_max), 0.32,
                                      th, 2.0)
    sp, sd = _run_subsurface(tx, rx, rot, it, r_t, r_r)
    big = np.full(tx.shape[0], 1e3)
    sp_all, sd_all = _run_subsurface(tx, rx, rot, it, big, big)
    assert np.array_equal(sp, sp_all) and np.array_equal(sd, sd_all)


def test_bistatic_point_target_delay_is_the_exact_snell_path():
    n, tops, bots, alpha = np.array([2.0]), np.zeros(1), np.array([np.inf]), np.zeros(1)
    tx = np.array([[-0.2, 0.05, 1.5]])
    rx = np.array([[0.2, 0.05, 1.45]])
    rot = np.eye(3)[None].copy()
    P = np.array([0.3, -0.25, -0.17])
    it = dict(x=P[:1], y=P[1:2], z=P[2:], zif=np.zeros(1), gx=np.zeros(1), gy=np.zeros(1), area=np.zeros(1),
              amp=np.ones(1), xtau=np.zeros(1), xloss=np.zeros(1), kind=np.ones(1, np.int8), ax=np.zeros(1),
              ay=np.zeros(1), rho=np.ones(1), spec=np.zeros(1))
    cs, ci, hx0, hy0, hnx, hny = build_grid_hash(it["x"], it["y"], 0.25)
    sp = np.zeros((1, 1, NF))
    sd = np.zeros((1, 1, NF))
    subsurface_kernel(tx, rx, rot, np.full(1, 10.0), np.full(1, 10.0), it["x"], it["y"], it["z"], it["zif"],
                      it["gx"], it["gy"],
                      it["area"], it["amp"], it["xtau"], it["xloss"], it["kind"], it["ax"], it["ay"], it["rho"],
                      it["spec"], cs, ci, hx0, hy0, 0.25, hnx, hny, n, tops, bots, alpha, FE, FH, CMIN, sp, sd,
                      T_START, DTF, 1.0, 1.0)
    sp = sp[:, 0]
    nz = np.nonzero(sp[0])[0]
    assert nz.size == 2 and nz[1] == nz[0] + 1
    tau = T_START + DTF * (nz[0] + sp[0, nz[1]] / (sp[0, nz[0]] + sp[0, nz[1]]))

    def brute(A):
        # minimise the travel time over refraction points on the line between A and P (plane of incidence)
        def t(u):
            Q = A[:2] + u * (P[:2] - A[:2])
            return (np.linalg.norm(np.append(Q, 0.0) - A) + 2.0 * np.linalg.norm(np.append(Q, 0.0) - P)) / C0
        return minimize_scalar(t, bounds=(0, 1), method="bounded", options={"xatol": 1e-12}).fun

    exact = brute(tx[0]) + brute(rx[0])
    assert abs(tau - exact) < 1e-13  # 0.1 ps


def test_surface_kernel_matches_unrestricted_python_reference():
    rng = np.random.default_rng(2)
    dx = 0.04
    ny, nx = 60, 60
    x0, y0 = -1.2, -1.2
    z = rng.normal(0, 0.01, (ny, nx))
    gy, gx = np.gradient(z, dx)
    tx, rx, rot = _antennas(3)
    tx[:, 2] = rx[:, 2] = 0.9
    n_soil = 2.0
    c = np.linspace(0, 1, 256)
    gs, gp = fresnel_reflection(1.0, n_soil, c)
    gtab = np.real(0.5 * (gs + gp))
    tilt = np.arccos(np.clip(rot[:, 2, 2], -1, 1))
    r_t = setup_mod.footprint_radius(tx[:, 2] + 0.05, tilt, 0.0, PAT.theta_max)
    r_r = setup_mod.footprint_radius(rx[:, 2] + 0.05, tilt, 0.0, PAT.theta_max)
    sd = np.zeros((3, NF))
    inv_norm = 1 / np.sqrt(1 + gx**2 + gy**2)
    surface_facets_kernel(tx, rx, rot, r_t, r_r, x0, y0, dx, z, gx, gy, inv_norm, gtab, FE, FH, CMIN, sd, T_START - 4e-9,
                          DTF)
    ref = np.zeros_like(sd)
    for s in range(3):
        for j in range(ny):
            for i in range(nx):
                P = np.array([x0 + i * dx, y0 + j * dx, z[j, i]])
                vt, vr = P - tx[s], P - rx[s]
                Rt, Rr = np.linalg.norm(vt), np.linalg.norm(vr)
                F = float(PAT.gain(rot[s].T @ (vt / Rt)) * PAT.gain(rot[s].T @ (vr / Rr)))
                if F == 0:
                    continue
                nrm = np.array([-gx[j, i], -gy[j, i], 1.0])
                ob = 0.5 * nrm @ (-vt / Rt - vr / Rr)
                if ob <= 0:
                    continue
                gam = float(np.real(np.mean(fresnel_reflection(1.0, n_soil, ob / np.linalg.norm(nrm)))))
                w = gam * F * dx * dx * ob / (2 * math.pi * C0 * Rt * Rr)
                pos = ((Rt + Rr) / C0 - (T_START - 4e-9)) / DTF
                i0 = int(pos)
                ref[s, i0] += w * (1 - (pos - i0))
                ref[s, i0 + 1] += w * (pos - i0)
    assert np.abs(ref).max() > 0
    assert np.max(np.abs(sd - ref)) < 1e-3 * np.abs(ref).max()


def test_synthesis_footprint_restriction_matches_unrestricted(monkeypatch):
    sc = Scene(layers=(SoilLayer(eps_r=4.0, sigma=0.005),), surface=Surface(rms_height=0.01, correlation_length=0.15),
               clutter=Clutter(density=30.0),
               targets=(Target("a", "disk", 0.1, 0.0, 0.05, material="metal", diameter=0.2, height=0.02),))
    radar = RadarConfig(coupling=False, snr_db=float("inf"))
    tx = np.array([[0.0, -0.067, 1.5], [0.3, 0.1, 1.4]])
    rx = np.array([[0.0, 0.067, 1.5], [0.3, 0.35, 1.45]])
    area = (-11.0, 11.0, -11.0, 11.0)  # covers the unrestricted 10 m radii, so both runs share one realisation
    a = synthesize(sc, radar, None, tx, rx, seed=2, area=area).samples
    monkeypatch.setattr(setup_mod, "footprint_radius", lambda h, t, s, th: np.full(np.shape(h), 10.0))
    b = synthesize(sc, radar, None, tx, rx, seed=2, area=area).samples
    assert np.max(np.abs(a - b)) <= 1e-6 * np.abs(b).max()


def test_quat_to_matrix_closed_form_and_bad_input():
    c, s = np.cos(0.3), np.sin(0.3)  # yaw 0.6 rad about z
    R = quat_to_matrix(np.array([[c, 0.0, 0.0, s], [2.0, 0.0, 0.0, 0.0]]))
    assert np.allclose(R[0], [[np.cos(0.6), -np.sin(0.6), 0], [np.sin(0.6), np.cos(0.6), 0], [0, 0, 1]])
    assert np.allclose(R[1], np.eye(3))  # normalised first
    with pytest.raises(ValueError, match="non-finite"):
        quat_to_matrix(np.zeros((1, 4)))
