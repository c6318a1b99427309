"""Campaign runner on a 2-worker Dask LocalCluster with cheap fake cases: failures, a killed worker, Ctrl-C,
resume by case key, and the table staying consistent throughout."""

from __future__ import annotations

from pathlib import Path

import pytest

from campaign_fakes import fake_case
from scenarios.campaign_results import RESULTS_FILE, read_rows
from scenarios.campaign_runner import plan_local_cluster, run_campaign
from scenarios.campaign_spec import load_campaign

pytestmark = pytest.mark.timeout(240)


def _campaign(tmp_path: Path, winds: str) -> object:
    p = tmp_path / "fake.toml"
    p.write_text(f'name = "fake"\nscenario = "regress-small"\nmetrics = ["pd", "pscr_mean_db", "flight_time_s"]\n'
                 f'[[grid]]\npath = "wind.mean_speed"\nvalues = [{winds}]\n'
                 '[[grid]]\npath = "flight.scheme"\nvalues = ["U-20", "U-40"]\n')
    return load_campaign(p)


def _run(c, out, **kw):
    return run_campaign(c, out, n_workers=2, memory_limit=1 << 30, case_fn=fake_case, **kw)


def test_failures_and_a_killed_worker_are_recorded_and_do_not_stop_the_campaign(tmp_path):
    c = _campaign(tmp_path, "0.0, 3.0, 13.0, 14.0")
    out = tmp_path / "out"
    rows = _run(c, out)
    table = read_rows(out / RESULTS_FILE)
    assert len(table) == len(rows) == 8 and len({r["case_key"] for r in table}) == 8
    by = {(r["wind.mean_speed"], r["flight.scheme"]): r for r in table}
    assert by[(3.0, "U-20")]["status"] == "ok" and by[(3.0, "U-20")]["pd"] == 0.75
    assert by[(3.0, "U-20")]["targets"] == 4 and by[(3.0, "U-20")]["software_version"]
    assert by[(13.0, "U-40")]["status"] == "failed" and "simulated failure" in by[(13.0, "U-40")]["error"]
    assert by[(14.0, "U-20")]["status"] == "failed" and "KilledWorker" in by[(14.0, "U-20")]["error"]
    # a rerun skips the ok cases and runs the failed ones again (they fail again)
    seen = []
    _run(c, out, progress=lambda d, t, row: seen.append(row["case"]))
    assert sorted(seen) == sorted(r["case"] for r in table if r["status"] == "failed")
    assert len(read_rows(out / RESULTS_FILE)) == 8


def test_ctrl_c_leaves_a_consistent_table_and_a_rerun_resumes(tmp_path):
    c = _campaign(tmp_path, "0.0, 1.0, 2.0, 3.0, 4.0, 5.0")
    out = tmp_path / "out"

    def interrupt(done, total, row):
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        _run(c, out, progress=interrupt)
    first = read_rows(out / RESULTS_FILE)
    assert len(first) == 3 and all(r["status"] == "ok" for r in first)
    assert not list(out.glob(".*.tmp"))  # no half-written table left beside it
    ran = []
    rows = _run(c, out, progress=lambda d, t, row: ran.append(row["case_key"]))
    assert len(ran) == len(c.cases) - 3 and not set(ran) & {r["case_key"] for r in first}
    assert sorted(r["case_key"] for r in rows) == sorted(k.key for k in c.cases)
    assert _run(c, out, progress=lambda *a: pytest.fail("nothing left to run")) == rows


def test_local_cluster_plan_from_the_measured_peak():
    gib = 1 << 30
    plan = plan_local_cluster(peak_mb=2048, n_workers=2, total_bytes=24 * gib)
    assert plan.n_workers == 2 and plan.memory_limit == int(1.5 * 2 * gib)
    tight = plan_local_cluster(peak_mb=10 * 1024, n_workers=4, total_bytes=24 * gib)
    assert tight.n_workers == 1  # 15 GiB per worker: only one fits in 90 % of 24 GiB


_SCRIPT = """
import sys
sys.path[:0] = {paths!r}
from campaign_fakes import slow_fake_case
from scenarios.campaign_runner import run_campaign
from scenarios.campaign_spec import load_campaign
run_campaign(load_campaign({spec!r}), {out!r}, n_workers=2, memory_limit=1 << 30, case_fn=slow_fake_case)
"""


def test_a_real_sigint_leaves_a_consistent_table(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    c = _campaign(tmp_path, "0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0")
    out = tmp_path / "out"
    here = str(Path(__file__).resolve().parent)
    script = _SCRIPT.format(paths=[here, str(Path(here).parent)], spec=str(c.source_path), out=str(out))
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and len(read_rows(out / RESULTS_FILE)) < 2:
            time.sleep(0.3)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
    assert b"KeyboardInterrupt" in err
    rows = read_rows(out / RESULTS_FILE)
    assert 2 <= len(rows) < len(c.cases) and all(r["status"] == "ok" for r in rows)
    assert len({r["case_key"] for r in rows}) == len(rows)


def test_an_existing_scheduler_is_used_unchanged(tmp_path):
    from distributed import LocalCluster

    c = _campaign(tmp_path, "0.0, 3.0")
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=True, dashboard_address=None) as cluster:
        rows = run_campaign(c, tmp_path / "out", scheduler=cluster.scheduler_address, case_fn=fake_case)
        assert len(cluster.workers) == 1  # not scaled or replaced
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows)
    assert len({r["pid"] for r in rows}) == 1
