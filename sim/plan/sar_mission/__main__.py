"""`python -m sim.plan.sar_mission` / `gprtwin plan-sar`: seed 002's mission design for one BS position."""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from sim.plan.sar_mission.benchmarks import BENCHMARKS, run_schemes
from sim.plan.sar_mission.model import constraint_violations
from sim.plan.sar_mission.params import TABLE1, SarParams

log = logging.getLogger(__name__)


def _bs(text: str) -> np.ndarray:
    """BS position from 'X,Y,Z' (m)."""
    vals = [float(v) for v in text.split(",")]
    if len(vals) != 3:
        raise argparse.ArgumentTypeError("--bs needs X,Y,Z in metres")
    return np.array(vals)


def build_parser() -> argparse.ArgumentParser:
    """Command-line arguments."""
    ap = argparse.ArgumentParser(prog="gprtwin plan-sar", description=__doc__)
    ap.add_argument("--bs", type=_bs, default=_bs("-150,25,25"), help="BS position X,Y,Z (m), default -150,25,25")
    ap.add_argument("--params", type=Path, default=TABLE1, help="parameter TOML (default: seed 002 Table I)")
    ap.add_argument("--gamma-db", type=float, default=None, help="override gamma (dB, per W at 1 m)")
    ap.add_argument("--slot-s", type=float, default=None, help="override the slot duration delta_t (s); README")
    ap.add_argument("--n-max", type=int, default=None, help="search N up to this (default: the eq. 42 bound)")
    ap.add_argument("--full", action="store_true", help="search every N up to the bound (no early stop)")
    ap.add_argument("--out", type=Path, default=Path("runs/plan-sar"), help="folder for result.json and figures")
    ap.add_argument("--no-plots", action="store_true", help="skip the figures")
    ap.add_argument("--json", action="store_true", help="print the result as one JSON object on the last line")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Run the N search of the proposed scheme and the three benchmarks; print and write the result."""
    argv = list(argv) if argv is not None else None
    if argv is not None:  # allow "--bs -150,25,25" (argparse reads a leading '-' as an option)
        for i in range(len(argv) - 1):
            if argv[i] == "--bs":
                argv[i:i + 2] = [f"--bs={argv[i + 1]}", ""]
        argv = [a for a in argv if a != ""]
    args = build_parser().parse_args(argv)
    over = {} if args.gamma_db is None else {"gamma_db": args.gamma_db}
    if args.slot_s is not None:
        over["slot_duration_s"] = args.slot_s
    p = SarParams.load(args.params, **over)
    t0 = time.perf_counter()
    res = run_schemes(args.bs, p, n_max=args.n_max, patience=None if args.full else 3)
    elapsed = time.perf_counter() - t0
    best = res["proposed"].best
    out: dict = {"N_star": res["proposed"].N_star, "coverage_m2": best.coverage_m2(p) if best else 0.0,
                 "bs_m": args.bs.tolist(), "gamma_db": p.gamma_db, "slot_s": p.delta_t_s, "n_bound_eq42": p.n_bound(),
                 "elapsed_s": elapsed}
    if best is not None:
        zs = best.z[:: p.M]
        viol = constraint_violations(best, args.bs, p)
        out.update(z_start_m=float(zs[0]), z_end_m=float(zs[-1]), z_sweeps_m=zs.tolist(),
                   sca_coverage_m2=best.coverage_history, max_violation=viol,
                   energy_used_wh=float((best.q[0] - best.q[-1]) / 3600.0))
    out["coverage_by_n"] = {str(k): v for k, v in res["proposed"].coverage_by_n.items()}
    out["benchmarks"] = {}
    for mode in BENCHMARKS:
        r = res[mode]
        c = r.best.coverage_m2(p) if r.best else 0.0
        out["benchmarks"][mode] = {"N_star": r.N_star, "coverage_m2": c,
                                   "gain_of_proposed": out["coverage_m2"] / c - 1.0 if c > 0 else None,
                                   "coverage_by_n": {str(k): v for k, v in r.coverage_by_n.items()}}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "result.json").write_text(json.dumps(out, indent=2))
    if not args.no_plots:
        from sim.plan.sar_mission.plots import write_figures

        write_figures(res, args.bs, args.out)
    lines = [f"seed 002 mission, BS at {args.bs.tolist()} m, gamma {p.gamma_db:g} dB, eq. 42 bound N <= {p.n_bound()}",
             f"  proposed          N* = {out['N_star']:3d}  coverage {out['coverage_m2']:10.1f} m^2"
             + (f"  z {out['z_start_m']:.1f} -> {out['z_end_m']:.1f} m" if best is not None else "")]
    for mode in BENCHMARKS:
        b = out["benchmarks"][mode]
        g = b["gain_of_proposed"]
        lines.append(f"  {mode:17s} N* = {b['N_star']:3d}  coverage {b['coverage_m2']:10.1f} m^2"
                     + (f"  proposed {100 * g:+.1f} %" if g is not None else ""))
    lines.append(f"  search {elapsed:.1f} s; written {args.out / 'result.json'}")
    print("\n".join(lines))
    if args.json:
        print(json.dumps({k: out[k] for k in ("N_star", "coverage_m2", "benchmarks", "bs_m", "gamma_db")}
                         | {"benchmarks": {m: {"N_star": out["benchmarks"][m]["N_star"],
                                               "coverage_m2": out["benchmarks"][m]["coverage_m2"]}
                                           for m in BENCHMARKS}}))
    return 0


if __name__ == "__main__":
    import sys

    logging.basicConfig(level=logging.WARNING)
    raise SystemExit(main(sys.argv[1:]))
