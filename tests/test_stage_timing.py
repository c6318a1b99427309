"""gprsar.stage_timing: per-stage seconds (on a fake clock), traced peak memory, RSS growth, refusals."""

from __future__ import annotations

import itertools
import tracemalloc

import numpy as np
import pytest

from gprsar.stage_timing import StageTiming, peak_rss_mb


def ticks():
    """A clock that reads 0, 1, 2, ... [s] on successive calls."""
    it = itertools.count()
    return lambda: float(next(it))


def test_seconds_add_up_and_span():
    timing = StageTiming(clock=ticks())  # started = 0
    with timing.stage("a") as s:  # 1 .. 2
        pass
    assert s.ok and s.seconds == 1.0 and s.traced_peak_mb is None
    with timing.stage("b"):  # 3 .. 4
        pass
    with timing.stage("a"):  # 5 .. 6
        pass
    assert timing.seconds == {"a": 2.0, "b": 1.0}
    assert timing.span_s == 6.0
    assert set(timing.rss_growth_mb) == {"a", "b"} and min(timing.rss_growth_mb.values()) >= 0.0
    assert timing.traced_peak_mb == {}


def test_failed_stage_is_recorded():
    timing = StageTiming(clock=ticks())
    with pytest.raises(RuntimeError):
        with timing.stage("boom") as s:
            raise RuntimeError("x")
    assert not s.ok and timing.seconds == {"boom": 1.0} and timing.active is None


def test_traced_peak_of_an_allocation():
    was_tracing = tracemalloc.is_tracing()
    timing = StageTiming(trace_memory=True)
    with timing.stage("alloc") as s:
        block = np.ones(16 * 2**20 // 8)  # 16 MiB
        del block
    with timing.stage("small"):
        pass
    assert s.traced_peak_mb >= 16.0
    assert timing.traced_peak_mb["alloc"] >= 16.0 > timing.traced_peak_mb["small"]
    assert tracemalloc.is_tracing() == was_tracing  # started for the stage and stopped after


def test_refuses_nesting_and_reserved_names():
    timing = StageTiming(reserved=("total",))
    for bad in ("", "total"):
        with pytest.raises(ValueError, match="empty or reserved"):
            with timing.stage(bad):
                pass
    with pytest.raises(ValueError, match="may not nest"):
        with timing.stage("outer"):
            with timing.stage("inner"):
                pass
    assert "inner" not in timing.seconds and "outer" in timing.seconds


def test_peak_rss_is_positive():
    assert peak_rss_mb() > 10.0
