"""Where a run puts its outputs (runs/<name>/...), per-stage wall time and memory, and a summary table."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable

from rich.console import Console
from rich.table import Table

from gprsar.stage_timing import StageSample, StageTiming

_RUN_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


class RunDir:
    """The output folder runs/<name>/ of one run and the paths of the files it holds."""

    def __init__(self, name: str, root: str | Path = "runs") -> None:
        """Create root/name/ and root/name/figures/ (name: letters, digits, '.', '_', '-')."""
        if not isinstance(name, str) or not _RUN_NAME.match(name) or ".." in name:
            raise ValueError(f"run name {name!r} must start with a letter or digit and hold only letters, digits, "
                             f"'.', '_' or '-'")
        self.name = name
        self.path = Path(root) / name
        self.figures.mkdir(parents=True, exist_ok=True)

    @property
    def report_json(self) -> Path:
        """runs/<name>/report.json."""
        return self.path / "report.json"

    @property
    def report_md(self) -> Path:
        """runs/<name>/report.md."""
        return self.path / "report.md"

    @property
    def dataset_h5(self) -> Path:
        """runs/<name>/dataset.h5 (gprsar dataset, see gprsar/DATASET.md)."""
        return self.path / "dataset.h5"

    @property
    def image_h5(self) -> Path:
        """runs/<name>/image.h5 (the 3D image)."""
        return self.path / "image.h5"

    @property
    def recording_rrd(self) -> Path:
        """runs/<name>/recording.rrd (Rerun recording)."""
        return self.path / "recording.rrd"

    @property
    def figures(self) -> Path:
        """runs/<name>/figures/."""
        return self.path / "figures"

    def figure(self, filename: str) -> Path:
        """Path of one figure file inside figures/ (a bare file name, no folders)."""
        if not filename or Path(filename).name != filename or filename in (".", ".."):
            raise ValueError(f"figure name {filename!r} must be a bare file name")
        return self.figures / filename

    def write_report(self, report: Mapping[str, Any]) -> Path:
        """Validate `report` against scenarios/report.schema.json and write it as report.json."""
        from scenarios.report_schema import validate_report

        validate_report(dict(report))
        self.report_json.write_text(json.dumps(report, indent=2, allow_nan=False) + "\n", encoding="utf-8")
        return self.report_json

    def __repr__(self) -> str:
        return f"RunDir({str(self.path)!r})"


class StageTimer:
    """Rich status line and a printed line per stage over gprsar.stage_timing.StageTiming (seconds, RSS growth)."""

    def __init__(self, console: Console | None = None, *, show: bool = True) -> None:
        """Start the run clock; `show` False keeps it silent."""
        self.console = console or Console(stderr=True)
        self.show = show
        self._timing = StageTiming(reserved=("total",))

    @contextmanager
    def stage(self, name: str) -> Iterator[Callable[[float, float], None]]:
        """Time the block as stage `name` (repeated names add up; stages may not nest).

        The block receives a `progress(done, total)` callback that shows the stage's percentage on the status line.
        """
        sample: StageSample | None = None
        try:
            with self._timing.stage(name) as sample:
                status = self.console.status(f"[bold]{name}[/] ...") if self.show else None

                def progress(done: float, total: float) -> None:
                    if status is not None and total > 0:
                        status.update(f"[bold]{name}[/] ... {min(100.0, 100.0 * done / total):3.0f} %")

                try:
                    if status is not None:
                        status.start()
                    yield progress
                finally:
                    if status is not None:
                        status.stop()
        finally:
            if sample is not None and self.show:
                mark = "[green]done[/]" if sample.ok else "[red]failed[/]"
                self.console.print(f"{mark} {name:<16} {sample.seconds:9.2f} s   peak RSS "
                                   f"+{sample.rss_growth_mb:7.1f} MiB")

    __call__ = stage

    @property
    def timings(self) -> dict[str, float]:
        """Seconds per stage plus 'total' (from the timer's start to the end of the last stage) for report.json."""
        return {**self._timing.seconds, "total": self._timing.span_s}

    @property
    def peak_rss_growth_mb(self) -> dict[str, float]:
        """Largest growth of the process's peak RSS during each stage [MiB]."""
        return dict(self._timing.rss_growth_mb)


def _cell(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return "-" if value is None else ("yes" if value else "no")
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def print_summary_table(rows: Sequence[Mapping[str, Any]], title: str, console: Console | None = None) -> Table:
    """Print rows (dicts, columns in first-seen key order; floats to 4 significant digits) as a rich table."""
    columns: list[str] = []
    for row in rows:
        for k in row:
            if k not in columns:
                columns.append(str(k))
    table = Table(title=title)
    for c in columns:
        table.add_column(c, justify="left")
    for row in rows:
        table.add_row(*(_cell(row.get(c)) if c in row else "" for c in columns))
    (console or Console()).print(table)
    return table
