"""Campaign statistics (Wilson interval, bootstrap mean, go/no-go wind limit), the atomic table and the plots."""

from __future__ import annotations

import math

import pytest

from scenarios.campaign_plots import write_plots
from scenarios.campaign_results import (bootstrap_mean, completed_keys, merge_row, read_rows, summary,
                                        wilson_interval, wind_limits, write_rows)


def test_wilson_interval_known_values():
    p, lo, hi = wilson_interval(8, 10)  # textbook: 0.8, [0.490, 0.943]
    assert p == 0.8 and lo == pytest.approx(0.4902, abs=1e-3) and hi == pytest.approx(0.9433, abs=1e-3)
    assert wilson_interval(0, 4)[1] == 0.0 and wilson_interval(4, 4)[2] == 1.0
    assert math.isnan(wilson_interval(0, 0)[0])


def test_bootstrap_mean_brackets_the_mean_and_is_seeded():
    x = [1.0, 2.0, 3.0, 4.0, 10.0, float("nan"), None]
    m, lo, hi = bootstrap_mean(x)
    assert m == 4.0 and lo < m < hi and bootstrap_mean(x) == (m, lo, hi)
    assert bootstrap_mean([5.0]) == (5.0, 5.0, 5.0) and math.isnan(bootstrap_mean([])[0])


def _rows():
    rows = []
    for scheme, detected in (("U-20", {0: 4, 3: 4, 6: 3, 9: 1}), ("3X-40", {0: 4, 3: 3, 6: 4, 9: 4})):
        for wind, k in detected.items():
            for rep in range(5):
                rows.append({"case_key": f"{scheme}{wind}{rep}", "status": "ok", "flight.scheme": scheme,
                             "wind.mean_speed": float(wind), "targets": 4, "targets_detected": k, "pd": k / 4,
                             "pscr_mean_db": 15.0 - wind + rep, "flight_time_s": 300.0 if scheme == "U-20" else 200.0,
                             "wall_s": 20.0})
    rows.append({"case_key": "bad", "status": "failed", "error": "RuntimeError: x", "flight.scheme": "U-20",
                 "wind.mean_speed": 0.0})
    return rows


def test_wind_limit_is_the_last_wind_before_pd_first_drops_below_the_stated_pd():
    lim = wind_limits(_rows(), 0.8)
    assert lim["U-20"] == {"estimate": 3.0, "conservative": 3.0, "max_tested_wind": 9.0}  # 20/20, 20/20, 15/20
    # 3X-40: 15/20 at 3 m/s fails the estimate; later winds do not count once it failed
    assert lim["3X-40"]["estimate"] == 0.0 and lim["3X-40"]["conservative"] == 0.0
    assert wind_limits(_rows(), 0.99)["U-20"]["conservative"] is None  # Wilson lower bound of 20/20 is < 0.99


def test_table_is_atomic_resumable_and_the_plots_are_written(tmp_path):
    rows = _rows()
    write_rows(tmp_path / "results.parquet", rows)
    back = read_rows(tmp_path / "results.parquet")
    assert len(back) == len(rows) and back[-1]["error"] == "RuntimeError: x" and back[-1]["pd"] is None
    assert "bad" not in completed_keys(back) and len(completed_keys(back)) == 40
    again = merge_row(back, {**back[-1], "status": "ok", "error": None})
    assert len(again) == len(back) and "bad" in completed_keys(again)
    assert not list(tmp_path.glob(".*.tmp"))
    s = summary(back, 0.8)
    assert s["ok"] == 40 and s["failed"] == 1 and s["flight_time_s_by_scheme"]["3X-40"]["mean"] == 200.0
    figs = write_plots(s, tmp_path)
    assert set(figs) == {"pd_vs_wind", "pscr_vs_wind", "flight_time"}
    assert all(p.stat().st_size > 5000 for p in figs.values())
