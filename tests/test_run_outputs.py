"""scenarios.run_outputs: RunDir paths, StageTimer timings and the rich summary table."""

from __future__ import annotations

import io
import json
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console

from gprsar.stage_timing import peak_rss_mb
from scenarios.run_outputs import RunDir, StageTimer, print_summary_table
sys.path.insert(0, str(Path(__file__).parent))
from test_report_schema import example_report  # noqa: E402


def test_run_dir_layout(tmp_path):
    run = RunDir("landmines-u20_s1", root=tmp_path)
    assert run.path == tmp_path / "landmines-u20_s1" and run.figures.is_dir()
    assert run.report_json.name == "report.json" and run.report_md.name == "report.md"
    assert run.dataset_h5.name == "dataset.h5" and run.image_h5.name == "image.h5"
    assert run.recording_rrd.name == "recording.rrd"
    assert run.figure("bscan.png") == run.figures / "bscan.png"
    RunDir("landmines-u20_s1", root=tmp_path)  # existing folder is fine
    for bad in ("", "../x", "a/b", ".hidden", "a b"):
        with pytest.raises(ValueError, match="run name"):
            RunDir(bad, root=tmp_path)
    with pytest.raises(ValueError, match="bare file name"):
        run.figure("../x.png")


def test_write_report_validates(tmp_path):
    run = RunDir("r", root=tmp_path)
    path = run.write_report(example_report())
    assert json.loads(path.read_text())["scheme"] == "U-20"
    bad = example_report()
    del bad["timing_s"]["total"]
    with pytest.raises(ValueError, match=r"\$\.timing_s: 'total' is a required property"):
        run.write_report(bad)


def test_stage_timer_two_stages():
    out = io.StringIO()
    timer = StageTimer(Console(file=out, width=100))
    with timer.stage("plan"):
        time.sleep(0.05)
    with timer("grow"):
        block = np.ones(40 * 2**20 // 8)  # 40 MiB touched
        block[::512] += 1.0
        time.sleep(0.02)
    del block
    t = timer.timings
    assert set(t) == {"plan", "grow", "total"}
    assert 0.05 <= t["plan"] < 1.0 and 0.02 <= t["grow"] < 1.0
    assert t["total"] >= t["plan"] + t["grow"]
    assert timer.peak_rss_growth_mb["grow"] >= 0.0
    text = out.getvalue()
    assert "plan" in text and "grow" in text and "done" in text
    with timer.stage("plan"):  # repeated names add up
        time.sleep(0.01)
    assert timer.timings["plan"] >= t["plan"] + 0.01


def test_stage_timer_records_failed_stage_and_rejects_nesting():
    timer = StageTimer(show=False)
    with pytest.raises(RuntimeError):
        with timer.stage("boom"):
            raise RuntimeError("x")
    assert "boom" in timer.timings
    with pytest.raises(ValueError, match="may not nest"):
        with timer.stage("outer"):
            with timer.stage("inner"):
                pass
    with pytest.raises(ValueError, match="reserved"):
        with timer.stage("total"):
            pass


def test_peak_rss_is_positive():
    assert peak_rss_mb() > 10.0


def test_summary_table_prints_all_columns():
    out = io.StringIO()
    table = print_summary_table([{"scenario": "landmines", "pd": 0.8333333, "detected": True},
                                 {"scenario": "ied", "pd": None, "fa": 3}], "Runs",
                                console=Console(file=out, width=120))
    text = out.getvalue()
    assert table.row_count == 2
    for s in ("Runs", "scenario", "landmines", "ied", "0.8333", "yes", "fa", "3"):
        assert s in text
