"""Campaign throughput on this machine: cases per hour and memory per worker with 1 and with N workers.

`python -m scenarios.campaign_bench [--spec throughput] [--workers 1 2]` runs the campaign afresh (new output
folders, nothing resumed) once per worker count on a LocalCluster and writes runs/bench/campaign.json: wall
time [s] of the whole campaign (cluster start included), cases per hour, mean case wall time [s], the largest
peak RSS of a worker [MiB], the speedup over the first worker count, and the load average before and after.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

from scenarios.campaign_runner import measured_peak_mb, run_campaign
from scenarios.campaign_spec import find_campaign, load_campaign

log = logging.getLogger(__name__)


def measure(spec: str, workers: Sequence[int], memory_limit_gib: float = 3.0) -> dict[str, Any]:
    """Run `spec` once per worker count into fresh folders; the throughput figures per worker count."""
    campaign = load_campaign(find_campaign(spec))
    out: dict[str, Any] = {"campaign": campaign.name, "cases": len(campaign.cases), "cores": os.cpu_count(),
                           "runs": []}
    for n in workers:
        tmp = Path(tempfile.mkdtemp(prefix=f"campaign-bench-{n}-"))
        try:
            load0 = os.getloadavg()
            t0 = time.perf_counter()
            rows = run_campaign(campaign, tmp, n_workers=n, memory_limit=int(memory_limit_gib * 2**30))
            wall = time.perf_counter() - t0
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        ok = [r for r in rows if r["status"] == "ok"]
        run = {"workers": n, "wall_s": wall, "ok": len(ok), "cases_per_hour": 3600.0 * len(ok) / wall,
               "case_wall_s_mean": sum(r["wall_s"] for r in ok) / max(1, len(ok)),
               "peak_rss_mb_per_worker": measured_peak_mb(rows), "loadavg_before": load0[0],
               "loadavg_after": os.getloadavg()[0]}
        log.info("%d worker(s): %.1f cases/h", n, run["cases_per_hour"])
        out["runs"].append(run)
    base = out["runs"][0]["cases_per_hour"]
    for r in out["runs"]:
        r["speedup"] = r["cases_per_hour"] / base
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: measure and write runs/bench/campaign.json; prints the JSON."""
    p = argparse.ArgumentParser(prog="campaign_bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--spec", default="throughput")
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    p.add_argument("--out", default="runs/bench/campaign.json")
    args = p.parse_args(argv)
    result = measure(args.spec, args.workers)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2))
    sys.stdout.write(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    from scenarios.console_logging import configure_logging

    configure_logging("INFO")
    sys.exit(main())
