"""Seed 002 mission design: original constraints C1-C11 on the returned solution, SCA monotonicity, eq. 42, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim.plan.sar_mission.__main__ import main as plan_sar_main
from sim.plan.sar_mission.model import constraint_violations, link_rate_bps, required_rate_bps, y_positions
from sim.plan.sar_mission.params import SarParams
from sim.plan.sar_mission.sca import MODES, solve_sca
from sim.plan.sar_mission.search import search_n

BS = np.array([-150.0, 25.0, 25.0])
TOL = 1e-6


@pytest.fixture(scope="module")
def table1() -> SarParams:
    return SarParams.load()


@pytest.mark.parametrize("gamma_db,N", [(20.0, 40), (5.0, 7), (0.0, 6)])
@pytest.mark.parametrize("mode", MODES)
def test_solution_meets_every_original_constraint(table1: SarParams, mode: str, gamma_db: float, N: int) -> None:
    p = SarParams.load(gamma_db=gamma_db)
    sol = solve_sca(N, BS, p, mode)
    assert sol is not None
    viol = constraint_violations(sol, BS, p)
    assert set(viol) == {f"C{i}" for i in range(1, 12)}
    assert max(viol.values()) <= TOL, viol
    zs, ps = sol.z.reshape(N, p.M), sol.P_sar.reshape(N, p.M)
    assert np.ptp(zs, axis=1).max() == 0.0 and np.ptp(ps, axis=1).max() == 0.0  # C4, C5 exactly
    if mode == "fixed_altitude":
        assert np.ptp(sol.z) <= 1e-9 * p.z_max_m
    if mode == "fixed_comm_power":
        assert np.ptp(sol.P_com) == 0.0
    if mode == "fixed_radar_power":
        assert np.ptp(sol.P_sar) == 0.0
    # the link carries the SAR data in every slot (eq. 19), independently of the checker
    d = np.linalg.norm(np.stack([sol.x, sol.y, sol.z], axis=1) - BS, axis=1)
    assert np.all(link_rate_bps(sol.P_com, d, p) >= (required_rate_bps(sol.z, p) + p.R_sl_bps) * (1 - TOL))


@pytest.mark.parametrize("gamma_db,N", [(20.0, 40), (0.0, 6), (5.0, 7)])
def test_sca_coverage_increases_monotonically(gamma_db: float, N: int) -> None:
    p = SarParams.load(gamma_db=gamma_db)
    sol = solve_sca(N, BS, p)
    h = np.array(sol.coverage_history)
    assert len(h) >= 2 and h[-1] > h[0]
    assert np.all(np.diff(h) >= 0.0)
    assert h[-1] == pytest.approx(sol.coverage_m2(p))


def test_checker_flags_broken_constraints(table1: SarParams) -> None:
    sol = solve_sca(5, BS, table1)
    bad = constraint_violations(sol, BS, table1)
    assert max(bad.values()) <= TOL
    sol.P_sar = sol.P_sar * 0.9  # SNR below SNR_min, and the battery no longer adds up
    sol.P_com[sol.P_com.size // 2] *= 0.5
    v = constraint_violations(sol, BS, table1)
    assert v["C7"] > 0.05 and v["C8"] > 0.0 and v["C11"] > 0.0


def test_y_positions_back_and_forth(table1: SarParams) -> None:
    y = y_positions(3, table1)
    M, dy = table1.M, table1.delta_y_m
    assert y[0] == 0.0 and y[M] == pytest.approx(M * dy) and y[2 * M] == pytest.approx(0.0)
    assert y.min() >= 0.0 and y.max() <= table1.L_m + 1e-12


def test_eq42_bound_and_search_stay_below_it() -> None:
    assert SarParams.load().n_bound() == 257  # 100 Wh, 140 W, delta_t = (50 m / 120) / 5 m/s
    p = SarParams.load(slot_duration_s=1.0, gamma_db=20.0)
    assert p.n_bound() == 21
    res = search_n(BS, p, patience=None)
    assert max(res.coverage_by_n) <= 21
    best = max(res.coverage_by_n.values())
    assert res.N_star == min(n for n, c in res.coverage_by_n.items() if c >= best / (1 + 1e-3))
    assert max(constraint_violations(res.best, BS, p).values()) <= TOL


def test_cli_json_last_line(tmp_path, capsys) -> None:
    rc = plan_sar_main(["--bs", "-150,25,25", "--gamma-db", "5", "--n-max", "4", "--no-plots", "--json",
                        "--out", str(tmp_path)])
    assert rc == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert last["N_star"] >= 1 and last["coverage_m2"] > 0
    assert set(last["benchmarks"]) == {"fixed_altitude", "fixed_comm_power", "fixed_radar_power"}
    for b in last["benchmarks"].values():
        assert set(b) == {"N_star", "coverage_m2"}
    assert (tmp_path / "result.json").exists()
