"""`make hil-twin`: the bench session against the twin standing in for both the autopilot and the radar.

Starts `python -m hil.twin --radar` (the MAVLink vehicle on UDP, the virtual radar on a pty, both on the
scenario's terrain, wind, sensors and scene) as a separate process, runs hil.bench.session against it over
the real socket and the real pty, then processes and scores the recorded dataset like a scenario run and
writes report.json / report.md with the offline chain on the same flight beside it (hil.bench.same_flight: the
twin's command log flown again offline) and, when asked, a `make scenario` run of the scenario.
"""

from __future__ import annotations

import logging
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable

from hil.bench.report import write_bench_report
from hil.bench.session import BenchConfig, BenchError, run_session
from hil.mavlink.connection import free_udp_port
from scenarios.model import Scenario

logger = logging.getLogger(__name__)
_RADAR_LINE = re.compile(r"virtual radar \(\S+\) on (\S+); amplitude scale (\S+) 1/m per count")


class TwinProcess:
    """`python -m hil.twin --radar` in a child process; its radar pty path and amplitude scale from its stdout."""

    def __init__(self, scenario: str, *, speedup: float, seed: int | None = None, api_port: int | None = None,
                 start_timeout_s: float = 180.0, radar_truth: str | None = None,
                 command_log: str | None = None) -> None:
        """scenario: library name or .toml path; start_timeout_s [s] (a cold numba cache compiles first)."""
        self.api_port = api_port or free_udp_port()
        cmd = [sys.executable, "-m", "hil.twin", "--scenario", scenario, "--speedup", str(speedup), "--radar",
               "--api-port", str(self.api_port), "--gcs-port", "0", "--parent-pid", str(os.getpid())] + (["--seed", str(seed)] if seed is not None
                                                                       else []) \
            + (["--radar-truth", radar_truth] if radar_truth else []) \
            + (["--command-log", command_log] if command_log else [])
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1,
                                     env={**os.environ, "PYTHONUNBUFFERED": "1"})
        self.lines: list[str] = []
        self.radar_path: str | None = None
        self.amplitude_scale: float | None = None
        found = threading.Event()

        def pump() -> None:
            assert self.proc.stdout is not None
            for line in self.proc.stdout:
                self.lines.append(line.rstrip())
                m = _RADAR_LINE.search(line)
                if m:
                    self.radar_path, self.amplitude_scale = m.group(1), float(m.group(2))
                    found.set()
            found.set()

        self._pump = threading.Thread(target=pump, name="twin-stdout", daemon=True)
        self._pump.start()
        if not found.wait(start_timeout_s) or self.radar_path is None:
            tail = "\n".join(self.lines[-20:])
            self.stop()
            raise BenchError(f"the twin did not start its radar within {start_timeout_s:.0f} s:\n{tail}")
        logger.info("twin up: API port %d, radar on %s", self.api_port, self.radar_path)

    def stop(self, timeout: float = 15.0) -> int | None:
        """SIGTERM, wait up to timeout [s], kill if needed; the exit code."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)
        self._pump.join(2.0)
        return self.proc.returncode


def _match_truth(d: Any, tr: Any) -> tuple[Any, Any] | None:
    """Rows (dataset, truth) of the same A-scans: same channel, nearest trigger time within 1 ms."""
    import numpy as np

    from gprsar.io import flags as F

    ii, jj = [], []
    for c in np.unique(d.channel):  # the same channel's A-scan nearest in time (steps are 47 ms apart)
        a = np.flatnonzero((d.channel == c) & (F.position_quality(d.flags) != F.POS_NONE))
        b = np.flatnonzero(tr["channel"] == c)
        if not a.size or not b.size:
            continue
        b = b[np.argsort(tr["t"][b])]
        k = np.clip(np.searchsorted(tr["t"][b], d.time[a]), 1, b.size - 1)
        k = np.where(np.abs(tr["t"][b][k - 1] - d.time[a]) < np.abs(tr["t"][b][k] - d.time[a]), k - 1, k)
        near = np.abs(tr["t"][b][k] - d.time[a]) < 1e-3
        ii.append(a[near])
        jj.append(b[k][near])
    if not ii or not sum(x.size for x in ii):
        return None
    return np.concatenate(ii), np.concatenate(jj)


def georeference_error(dataset: Path, truth_npz: Path) -> dict[str, Any] | None:
    """The bench's TX positions against the twin's true ones, per axis [m]: mean, rms, max, scans compared."""
    import numpy as np

    from gprsar.io.dataset import read_dataset

    if not Path(truth_npz).exists():
        return None
    from hil.twin.virtual_radar import read_radar_truth

    d = read_dataset(dataset, with_truth=False)
    tr = read_radar_truth(truth_npz)
    m = _match_truth(d, tr)
    if m is None:
        return None
    i, j = m
    e = d.tx_pos[i] - tr["tx_pos"][j]
    return {"scans": int(i.size), "mean_m": e.mean(axis=0).tolist(), "rms_m": np.sqrt((e ** 2).mean(axis=0)).tolist(),
            "max_m": np.abs(e).max(axis=0).tolist()}


def with_true_positions(dataset: Path, truth_npz: Path, out: Path) -> int:
    """A copy of `dataset` whose TX / RX positions are the twin's true ones (the same flight and the same samples
    as the bench recorded, geo-referenced perfectly); scans without a match are left out. Rows written."""
    import dataclasses

    import numpy as np

    from gprsar.io.dataset import read_dataset, write_dataset

    from hil.twin.virtual_radar import read_radar_truth

    d = read_dataset(dataset)
    tr = read_radar_truth(truth_npz)
    m = _match_truth(d, tr)
    if m is None:
        raise BenchError(f"no A-scan of {dataset} matches the twin's truth {truth_npz}")
    i, j = m
    order = np.argsort(i)
    i, j = i[order], j[order]
    sub = d.select(i)
    write_dataset(out, dataclasses.replace(sub, tx_pos=tr["tx_pos"][j], rx_pos=tr["rx_pos"][j]))
    return int(i.size)


def same_slice_pscr(s: Scenario, bench_image: Path, other_image: Path) -> dict[str, dict[str, float]]:
    """Per target: the slice [m] where the bench's image peaks (PSCR's own choice) and both images' PSCR [dB] on
    that slice, so that two images compare where a target's top and bottom faces echo alike (a 12 cm disk 5 cm
    deep: the argmax flips between slices 10 cm apart whose clutter differs tenfold)."""
    from gprsar.io.image import read_image
    from gprsar.metrics.pscr import pscr_details

    a, b = read_image(bench_image), read_image(other_image)
    out = {}
    for t in s.scene.targets:
        d = pscr_details(a, t, s.scoring.clutter_region)
        out[t.id] = {"z_m": d["z_t"], "bench_db": d["pscr_db"],
                     "other_db": pscr_details(b, t, s.scoring.clutter_region, d["z_t"])["pscr_db"]}
    return out


def run_twin_session(s: Scenario, scenario_ref: str, out: Path, *, speedup: float = 10.0,
                     compare_offline: bool = False, announce: Callable[[str], None] = print) -> dict[str, Any]:
    """The whole `make hil-twin` run into `out`; returns report.json's content."""
    from scenarios.runner import process_scenario_dataset

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    twin = TwinProcess(scenario_ref, speedup=speedup, seed=s.seed, radar_truth=str(out / "radar_truth.npz"),
                       command_log=str(out / "commands.jsonl"))
    announce(f"twin vehicle on udp 127.0.0.1:{twin.api_port}, virtual radar on {twin.radar_path}")
    try:
        # the twin's clock pauses while its virtual radar holds the simulation back: no reboot rule on gaps
        session = run_session(BenchConfig(s, f"udpin:127.0.0.1:{twin.api_port}", twin.radar_path, out,
                                          vehicle_clock_runs_in_gaps=False), announce)
    finally:
        rc = twin.stop()
        (out / "twin.log").write_text("\n".join(twin.lines) + "\n", encoding="utf-8")
    announce(f"twin stopped (exit {rc}); processing the recorded dataset")
    summary = process_scenario_dataset(s, out / "dataset.h5", out)
    georef = georeference_error(out / "dataset.h5", out / "radar_truth.npz")
    truth_run = None
    if georef:
        session["georeference_error"] = georef
        # the same flight and samples with perfect positions: what the bench's geo-referencing costs
        tdir = out / "true-positions"
        tdir.mkdir(exist_ok=True)
        with_true_positions(out / "dataset.h5", out / "radar_truth.npz", tdir / "dataset.h5")
        truth_run = process_scenario_dataset(s, tdir / "dataset.h5", tdir)
    same = None
    if (out / "commands.jsonl").exists():
        from hil.bench.same_flight import same_flight_offline

        announce("the offline chain on the same flight (the twin's command log flown again)")
        truth = out / "radar_truth.npz"
        same = same_flight_offline(s, out / "commands.jsonl", out / "offline-same-flight",
                                   radar_truth=truth if truth.exists() else None)
        same["same_slice"] = same_slice_pscr(s, out / "image.h5", out / "offline-same-flight" / "image.h5")
    offline = None
    if compare_offline:
        from scenarios.runner import run_scenario

        announce("offline run of the same scenario for comparison")
        offline = run_scenario(s, out / "offline", show=False)
    report = write_bench_report(s, out, session, summary, offline, speedup=speedup,
                                wall_s=time.monotonic() - t0, true_positions=truth_run, same_flight=same)
    return report
