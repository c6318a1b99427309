"""Figures 2-5 of seed 002 from a solved mission: trajectory, comm and radar power, coverage versus N."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sim.plan.sar_mission.search import SearchResult  # noqa: E402


def write_figures(results: dict[str, SearchResult], bs: np.ndarray, out: Path) -> list[Path]:
    """Write fig2_trajectory.png, fig3_comm_power.png, fig4_radar_power.png, fig5_coverage_vs_n.png into out."""
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    sol = results["proposed"].best
    if sol is not None:
        fig = plt.figure(figsize=(6, 5))
        ax = fig.add_subplot(projection="3d")
        ax.plot(sol.x, sol.y, sol.z, lw=1.2, label="UAV")
        ax.scatter(*bs, color="r", marker="^", label="BS")
        ax.set_xlabel("x range (m)"); ax.set_ylabel("y azimuth (m)"); ax.set_zlabel("z (m)")
        ax.set_title(f"Fig. 2: N* = {sol.N}"); ax.legend()
        paths.append(out / "fig2_trajectory.png"); fig.savefig(paths[-1], dpi=120); plt.close(fig)
        n = np.arange(1, len(sol.z) + 1)
        for name, arr, label in (("fig3_comm_power.png", sol.P_com, "P_com (W)"),
                                 ("fig4_radar_power.png", sol.P_sar, "P_sar (W)")):
            fig, ax = plt.subplots(figsize=(6, 3.5))
            ax.plot(n, arr); ax.set_xlabel("time slot n"); ax.set_ylabel(label); ax.grid(alpha=0.3)
            paths.append(out / name); fig.tight_layout(); fig.savefig(paths[-1], dpi=120); plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 4))
    for mode, res in results.items():
        ns = sorted(res.coverage_by_n)
        ax.plot(ns, [res.coverage_by_n[k] for k in ns], marker=".", label=f"{mode} (N*={res.N_star})")
    ax.set_xlabel("number of sweeps N"); ax.set_ylabel("coverage (m^2)"); ax.grid(alpha=0.3); ax.legend()
    ax.set_title(f"Fig. 5: BS at {list(map(float, bs))} m")
    paths.append(out / "fig5_coverage_vs_n.png"); fig.tight_layout(); fig.savefig(paths[-1], dpi=120); plt.close(fig)
    return paths
