"""The offline chain on the flight a bench session flew: the twin's command log flown again offline, then the
offline runner's radar trigger timeline, forward model, dataset and processing.

`make hil-twin` compares its bench image with two offline runs:
- `make scenario` itself (the time-parametrised survey, another flight of the same scenario and seed), and
- this one: the same commands on a fresh twin autopilot (sim.flight.mission_flight.replay_flight_log: the
  same path to the bit, tests/test_hil_twin_offline_equivalence), imaged by the offline chain with the scans
  placed where the bench places them (sensors.georef = "autopilot": the flight controller's estimate, which
  is what the bench gets over MAVLink), and the A-scans taken at the twin radar's own trigger events
  (radar_truth.npz: the trigger phase alone moves a small target's PSCR by up to 2 dB, measured on one
  regress-small flight over four phases). What differs from the bench is then only what the bench adds: int16
  counts over the serial link, the clock map, 10 Hz telemetry interpolated, and the noise of other A-scans
  (per-step noise streams; < 0.03 dB over four draws).
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path
from typing import Any

from hil.bench.session import mission_of
from hil.twin.build import build_autopilot
from hil.twin.core_factory import scenario_twin_setup
from hil.twin.virtual_radar import read_radar_truth, trigger_events
from scenarios.model import Scenario
from sim.flight.command_log import read_command_log
from sim.flight.mission_flight import replay_flight_log

logger = logging.getLogger(__name__)


def same_flight_offline(s: Scenario, command_log: str | Path, out: str | Path,
                        radar_truth: str | Path | None = None) -> dict[str, Any]:
    """Fly `command_log` again offline and image it with the offline chain into `out`; the processing summary.

    radar_truth: the twin virtual radar's truth file, whose trigger events the offline radar then fires on
    (its own free-running clock model otherwise)."""
    from scenarios.run_outputs import StageTimer
    from scenarios.runner import process_scenario_dataset, record_flight

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    commands = read_command_log(command_log)
    plan, _, _, sweeps, _, _, _ = mission_of(s)
    autopilot = build_autopilot(scenario_twin_setup(s))
    log = replay_flight_log(autopilot, commands, sweeps, planned_height_agl=s.flight.height_agl,
                            planned_speed=s.flight.speed)
    logger.info("same flight replayed offline: %d commands, %.1f s, %d rows on sweeps", len(commands),
                float(log.t[-1] - log.t[0]), int((log.sweep >= 0).sum()))
    s_ap = dataclasses.replace(s, sensors=dataclasses.replace(s.sensors, georef="autopilot"))
    timer = StageTimer(show=False)
    events = trigger_events(read_radar_truth(radar_truth)) if radar_truth is not None else None
    record_flight(s_ap, log, out / "dataset.h5", plan.scheme, timer, creator="gprsar-twin offline, bench flight",
                  trigger_events=events)
    summary = process_scenario_dataset(s_ap, out / "dataset.h5", out)
    summary["trigger_events"] = "twin radar" if events is not None else "clock model"
    return summary
