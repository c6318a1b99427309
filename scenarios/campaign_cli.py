"""`gprtwin campaign SPEC [--out DIR] [--scheduler tcp://host:8786] [--workers N]` and `make campaign`.

Validates the campaign file (every problem at once, exit 2), runs the pending cases on Dask (a LocalCluster by
default), shows a line per finished case, then writes results.parquet, summary.json and the figures into
runs/campaigns/<name>/ (or --out). Ctrl-C stops it with a consistent table (exit 130); a rerun resumes.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Sequence

from rich.console import Console

from scenarios.cli import EXIT_FAILED, EXIT_OK, Subcommand, register


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The campaign command's arguments."""
    p.add_argument("spec", metavar="SPEC", help="campaign file (scenarios/campaigns/*.toml) or a library name")
    p.add_argument("--out", default=None, help="output folder (default runs/campaigns/<name>)")
    p.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler (tcp://host:8786)")
    p.add_argument("--workers", type=int, default=None, help="local workers (default: cores, memory permitting)")
    p.add_argument("--memory-limit", type=float, default=None,
                   help="memory limit per local worker [GiB] (default: 1.5 x the measured peak of one case)")
    p.add_argument("--validate", action="store_true", help="only check the file and list its cases")


def finish(campaign: Any, out: Path, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Write summary.json and the figures of the table's rows; returns the summary."""
    from scenarios.campaign_plots import write_plots
    from scenarios.campaign_results import summary

    summ = summary(rows, campaign.pd_required)
    figs = write_plots(summ, out)
    summ["figures"] = {k: str(v.name) for k, v in figs.items()}
    (out / "summary.json").write_text(json.dumps(summ, indent=2, default=str))
    return summ


def run(args: argparse.Namespace) -> int:
    """Run the command; exit 0 when every case is ok, 1 when some failed."""
    from scenarios.campaign_results import read_rows, RESULTS_FILE
    from scenarios.campaign_runner import run_campaign
    from scenarios.campaign_spec import find_campaign, load_campaign

    console = Console(stderr=True, soft_wrap=True)  # one line per case, never wrapped
    campaign = load_campaign(find_campaign(args.spec))
    out = Path(args.out) if args.out else Path("runs") / "campaigns" / campaign.name
    if args.validate:
        console.print(f"{campaign.source_path}: OK, {len(campaign.cases)} case(s) of {campaign.scenario_path.name}, "
                      f"varying {', '.join(campaign.varied) or 'nothing'}")
        for c in campaign.cases:
            console.print(f"  {c.index:4d} {c.key} {c.label()}")
        return EXIT_OK
    console.print(f"campaign [bold]{campaign.name}[/]: {len(campaign.cases)} case(s) -> {out}")

    def progress(done: int, total: int, row: dict[str, Any]) -> None:
        ok = row["status"] == "ok"
        pd = f" Pd {row['pd']:.2f}" if ok and row.get("pd") is not None else ""
        pscr = f" PSCR {row['pscr_mean_db']:.1f} dB" if ok and row.get("pscr_mean_db") is not None else ""
        err = "" if ok else f" [red]{row['error']}[/]"
        console.print(f"[{done}/{total}] {row['case']}: {row['status']} in {row['wall_s'] or 0:.1f} s{pd}{pscr}{err}")

    try:
        rows = run_campaign(campaign, out, scheduler=args.scheduler, n_workers=args.workers,
                            memory_limit=int(args.memory_limit * 2**30) if args.memory_limit else None,
                            progress=progress)
    except KeyboardInterrupt:
        console.print(f"interrupted: {out / RESULTS_FILE} holds every case finished so far; rerun to resume")
        rows = read_rows(out / RESULTS_FILE)
        if rows:
            finish(campaign, out, rows)
        raise
    summ = finish(campaign, out, rows)
    console.print(f"{summ['ok']} ok, {summ['failed']} failed of {summ['cases']}; wrote {out / RESULTS_FILE}, "
                  f"summary.json, {', '.join(summ['figures'].values())}")
    for scheme, lim in summ["wind_limit_m_s"].items():
        console.print(f"  {scheme}: go up to {lim['estimate']} m/s at Pd >= {campaign.pd_required:g} "
                      f"(by the Wilson lower bound: {lim['conservative']}; tested up to {lim['max_tested_wind']})")
    return EXIT_OK if summ["failed"] == 0 else EXIT_FAILED


register(Subcommand(
    "campaign", "run a campaign (many cases of a scenario) on Dask: Parquet table, Pd / PSCR figures with CIs",
    add_arguments, run, __doc__.split("\n\n")[1].replace("\n", " ")))


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m scenarios.campaign_cli SPEC ...`: the same as `gprtwin campaign SPEC ...`."""
    from scenarios.cli import main as cli_main

    return cli_main(["campaign", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
