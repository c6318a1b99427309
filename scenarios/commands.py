"""The `gprtwin` subcommands beyond `validate`: scenario, process, plan, coverage, realism, bench, regress, paper.

Each one is a thin shell over the module that does the work, so `gprtwin X` and `make X` run the same code.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from scenarios.cli import (EXIT_OK, EXIT_USER_ERROR, Subcommand, add_scenario_arguments, register,
                           scenario_from_args)


def _scenario_arguments(p: argparse.ArgumentParser) -> None:
    add_scenario_arguments(p)
    p.add_argument("--out", default=None, help="run directory (default: runs/<scenario name>)")
    p.add_argument("--quiet", action="store_true", help="no progress display or summary table")


def _scenario_run(args: argparse.Namespace) -> int:
    from scenarios.runner import run_scenario

    s = scenario_from_args(args)
    out = Path(args.out) if args.out else Path("runs") / s.name
    report = run_scenario(s, out, show=not args.quiet)
    print(f"wrote {out}/report.json, report.md, dataset.h5, image.h5, recording.rrd "
          f"(total {report['timing_s']['total']:.1f} s)")
    return EXIT_OK


register(Subcommand(
    "scenario", "fly a scenario in the twin, synthesise the radar data, process, score and report",
    _scenario_arguments, _scenario_run,
    "plan -> fly (MuJoCo, wind, control, sensors) -> radar trigger timeline -> forward model -> dataset.h5 -> "
    "processing chain -> CFAR -> score -> report. Writes runs/<name>/ (report.json, report.md, figures/, "
    "dataset.h5, image.h5, recording.rrd)."))


def _passthrough(module: str, prog_help: str):
    """A subcommand that hands its remaining arguments to `module.main(argv)`."""

    def add(p: argparse.ArgumentParser) -> None:
        p.add_argument("args", nargs="*", help=f"arguments of {module} (see `--help` there)")

    def run(args: argparse.Namespace) -> int:
        import importlib

        main = importlib.import_module(module).main
        rest = [a for a in args.args if a != "--"]
        try:
            return int(main(rest) or 0)
        except ValueError as exc:  # the modules' user errors (bad dataset, missing parameter)
            print(f"gprtwin: error: {exc}", file=sys.stderr)
            return EXIT_USER_ERROR

    return add, run


for _name, _module, _help in (
    ("process", "scenarios.process",
     "process a dataset.h5 (any source) into image.h5, detections.json, metrics and figures"),
    ("plan", "sim.plan.__main__", "plan a U-dx / 3X-dx survey; export a QGroundControl .plan and MAVLink items"),
    ("plan-sar", "sim.plan.sar_mission.__main__",
     "seed 002 UAV-SAR mission: trajectory and power optimisation (SCA, CasADi), N search, benchmarks"),
    ("coverage", "scenarios.coverage", "samples-per-cell coverage of a planned scheme or of a flown dataset"),
    ("realism", "sim.flight.realism_vs_wind", "flown-path realism of the U-20 mission from calm to severe wind"),
    ("bench", "scenarios.benchmarks.run", "run the speed benchmarks into runs/bench/bench.json"),
    ("regress", "scenarios.regress", "reduced scenario compared with the committed PSCR/timing baseline"),
    ("paper", "scenarios.paper", "the seed papers' tables (scheme comparison, timings, PSCR) reproduced"),
):
    _add, _run = _passthrough(_module, _help)
    register(Subcommand(_name, _help, _add, _run, passthrough=True))
