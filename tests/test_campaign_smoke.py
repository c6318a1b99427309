"""The CI smoke campaign (scenarios/campaigns/smoke.toml): real regress-small cases through `run_scenario` on a
2-worker Dask LocalCluster via `gprtwin campaign`, then a rerun that skips every completed case."""

from __future__ import annotations

import json

import pytest

from scenarios.campaign_results import RESULTS_FILE, read_rows
from scenarios.campaign_spec import find_campaign, load_campaign
from scenarios.cli import main

pytestmark = pytest.mark.timeout(600)


def test_smoke_campaign_on_two_workers_then_resume(tmp_path, capsys):
    out = tmp_path / "smoke"
    spec = load_campaign(find_campaign("smoke"))
    rc = main(["campaign", "smoke", "--out", str(out), "--workers", "2", "--memory-limit", "3"])
    assert rc == 0
    rows = read_rows(out / RESULTS_FILE)
    assert len(rows) == len(spec.cases) and all(r["status"] == "ok" for r in rows)
    assert {r["case_key"] for r in rows} == {c.key for c in spec.cases}
    for r in rows:
        assert 0.0 <= r["pd"] <= 1.0 and r["targets"] == 4 and r["flight_time_s"] > 0
        assert r["pscr_mean_db"] is not None and r["t_fly_s"] > 0 and r["wall_s"] > 0 and r["software_version"]
        assert (out / "cases" / r["case_key"] / "report.json").is_file()
        assert not (out / "cases" / r["case_key"] / "dataset.h5").exists()  # keep_files = false
    assert len({r["pid"] for r in rows}) == 2  # both workers ran cases
    summ = json.loads((out / "summary.json").read_text())
    assert set(summ["wind_limit_m_s"]) == {"U-40"}
    for name in ("pd_vs_wind.png", "pscr_vs_wind.png", "flight_time.png"):
        assert (out / name).stat().st_size > 5000
    err = capsys.readouterr().err
    assert f"[{len(spec.cases)}/{len(spec.cases)}]" in err and "go up to" in err
    # resume: nothing left to run, the table is unchanged
    assert main(["campaign", "smoke", "--out", str(out), "--workers", "2", "--memory-limit", "3"]) == 0
    assert read_rows(out / RESULTS_FILE) == rows
