"""Wall time and memory per named stage: the one timer behind the chain's stages, the runner and the benchmarks.

`StageTiming.stage(name)` measures the block's wall time [s], the growth of the process's peak resident set
size [MiB] and, when asked, the block's tracemalloc peak [MiB]; a name used again adds its seconds and keeps the
larger memory figures. Stages may not nest (the tracemalloc peak and the RSS growth are process-wide). No
printing: the display layers (the scenario runner's status line, the chain's progress callback) read the
`StageSample` the block yields, whose fields are filled in when the block ends, normally or by an exception.
"""

from __future__ import annotations

import logging
import resource
import sys
import time
import tracemalloc
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

logger = logging.getLogger(__name__)


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far [MiB]."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024.0 * 1024.0) if sys.platform == "darwin" else peak / 1024.0  # bytes on macOS, KiB on Linux


@dataclass
class StageSample:
    """One pass through a stage; seconds [s] and the memory figures [MiB] are set when the block ends."""

    name: str
    seconds: float = float("nan")
    rss_growth_mb: float = float("nan")
    traced_peak_mb: float | None = None  # None when memory was not traced
    ok: bool = False  # the block ended without an exception


class StageTiming:
    """Wall time [s], peak-RSS growth [MiB] and optionally the tracemalloc peak [MiB] of named stages."""

    def __init__(self, *, trace_memory: bool = False, reserved: Iterable[str] = (),
                 clock: Callable[[], float] = time.perf_counter) -> None:
        """Start the clock [s]; trace_memory records each stage's tracemalloc peak; `reserved` names are refused.

        With trace_memory, a stage run while tracemalloc is not tracing starts it for the block and stops it
        after (tracing slows allocation-heavy code); while it is tracing, the stage resets its peak.
        """
        self.trace_memory = trace_memory
        self.reserved = frozenset(reserved)
        self.seconds: dict[str, float] = {}  # summed over the passes of each name [s]
        self.rss_growth_mb: dict[str, float] = {}  # largest growth of the peak RSS in one pass [MiB]
        self.traced_peak_mb: dict[str, float] = {}  # largest tracemalloc peak of one pass [MiB]
        self.clock = clock
        self.started = clock()  # clock() at construction [s]
        self.last_end = self.started  # clock() at the end of the latest stage [s]
        self.active: str | None = None

    @property
    def span_s(self) -> float:
        """Seconds from the construction to the end of the latest stage [s]."""
        return self.last_end - self.started

    @contextmanager
    def stage(self, name: str) -> Iterator[StageSample]:
        """Time the block as stage `name`; yields its StageSample (complete once the block has ended)."""
        if not name or name in self.reserved:
            raise ValueError(f"stage name {name!r} is empty or reserved")
        if self.active is not None:
            raise ValueError(f"stage {name!r} started inside stage {self.active!r}; stages may not nest")
        self.active = name
        sample = StageSample(name)
        started_tracing = self.trace_memory and not tracemalloc.is_tracing()
        if started_tracing:
            tracemalloc.start()
        elif self.trace_memory:
            tracemalloc.reset_peak()
        rss0 = peak_rss_mb()
        t0 = self.clock()
        try:
            yield sample
            sample.ok = True
        finally:
            t1 = self.clock()
            sample.seconds = t1 - t0
            sample.rss_growth_mb = max(0.0, peak_rss_mb() - rss0)
            if self.trace_memory:
                sample.traced_peak_mb = tracemalloc.get_traced_memory()[1] / 2**20
                if started_tracing:
                    tracemalloc.stop()
            self._add(sample)
            self.last_end = t1
            self.active = None

    def _add(self, s: StageSample) -> None:
        self.seconds[s.name] = self.seconds.get(s.name, 0.0) + s.seconds
        self.rss_growth_mb[s.name] = max(self.rss_growth_mb.get(s.name, 0.0), s.rss_growth_mb)
        if s.traced_peak_mb is not None:
            self.traced_peak_mb[s.name] = max(self.traced_peak_mb.get(s.name, 0.0), s.traced_peak_mb)
        logger.debug("stage %s %s: %.3f s, peak RSS +%.1f MiB", s.name, "done" if s.ok else "failed", s.seconds,
                  s.rss_growth_mb)
