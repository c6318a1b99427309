"""`make replay RUN=dir`: geo-reference and process a recorded bench session again, offline, from what the
links carried (bench.tlog as pymavlink reads it, radar.bin in the wire format of hil/PROTOCOL.md), e.g. with
other processing settings. The recorder is the live one: the whole telemetry log first, then every frame."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from pymavlink import mavutil

from gprsar.io.dataset import DatasetWriter
from gprsar.radar.array_presets import array_preset
from hil.bench.recorder import BenchRecorder
from hil.bench.session import TELEMETRY, BenchError, local_origin_enu, mission_of
from hil.radar.frame_format import AScanFrame
from hil.radar.stream_parser import StreamParser
from scenarios.model import Scenario

logger = logging.getLogger(__name__)


def replay_dataset(s: Scenario, run_dir: Path, dataset: Path) -> dict[str, Any]:
    """Write `dataset` from run_dir's bench.tlog and radar.bin; returns the recorder and parser counters."""
    run_dir = Path(run_dir)
    geometry = array_preset(s.radar.array)
    plan, home, _, sweeps, _, _, _ = mission_of(s)
    from scenarios.runner import dataset_header

    tlog = mavutil.mavlink_connection(str(run_dir / "bench.tlog"))
    msgs, origin = [], None
    while True:
        m = tlog.recv_match(type=list(TELEMETRY) + ["HOME_POSITION"])
        if m is None:
            break
        if m.get_type() == "HOME_POSITION":
            origin = local_origin_enu(m, home) if origin is None else origin
        else:
            msgs.append(m)
    if origin is None:
        raise BenchError(f"{run_dir / 'bench.tlog'} holds no HOME_POSITION: the local origin is unknown")
    with DatasetWriter(dataset, **dataset_header(s, geometry, plan.scheme, "gprsar-twin bench replay")) as w:
        w.write_truth(targets=s.scene.targets, scene=s.scene)
        rec = BenchRecorder(w, geometry, sweeps=sweeps, origin_enu=origin, sampling=(s.radar.dt, s.radar.t0, s.radar.f_min, s.radar.f_max))
        for m in msgs:
            rec.on_message(m)
        parser = StreamParser()
        with open(run_dir / "radar.bin", "rb") as f:
            while chunk := f.read(1 << 16):
                for fr in parser.feed(chunk):
                    if isinstance(fr, AScanFrame):
                        rec.on_frame(fr)
                rec.flush()
        for fr in parser.expire():
            if isinstance(fr, AScanFrame):
                rec.on_frame(fr)
        rec.finish()
    import dataclasses

    return {"recorder": dataclasses.asdict(rec.counters), "parser": dataclasses.asdict(parser.counters),
            "telemetry_messages": len(msgs)}
