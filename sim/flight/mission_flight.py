"""Offline driver of the autopilot: fly a mission (or replay a bench session's command log) as fast as the CPU
allows, recording the vehicle at every control step.

The real-time twin (hil.twin) steps the same `Autopilot` in lockstep with the wall clock while MAVLink commands
arrive; here the commands come from a list, each applied before the control step its `step` names. A command
log taken from a live twin therefore flies the same path here, on a fresh core of the same setup (same seed,
wind and sensors), as it flew through MAVLink.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from sim.flight.autopilot import Autopilot, Command
from sim.flight.guidance import Leg

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class MissionTrack:
    """The vehicle at each control step t = k dt [s]: true and estimated reference-point position [m ENU], true
    height above ground [m], armed flag, guidance mode and current mission item number."""

    t: np.ndarray  # [n] s
    pos_true_enu: np.ndarray  # [n, 3] m
    pos_est_enu: np.ndarray  # [n, 3] m
    h_agl_true: np.ndarray  # [n] m
    armed: np.ndarray  # [n] bool
    mode: tuple[str, ...]  # [n] guidance mode
    mission_seq: np.ndarray  # [n] int, -1 without a mission

    def at(self, t: np.ndarray) -> np.ndarray:
        """Indices of the steps at times t [s] (nearest step; ValueError outside the track)."""
        t = np.asarray(t, dtype=float)
        dt = float(self.t[1] - self.t[0]) if len(self.t) > 1 else 1.0
        k = np.rint((t - self.t[0]) / dt).astype(int)
        if k.size and (k.min() < 0 or k.max() >= len(self.t)):
            raise ValueError(f"times outside the track ({self.t[0]:.2f} .. {self.t[-1]:.2f} s)")
        return k


def fly_commands(autopilot: Autopilot, commands: Sequence[Command], until_step: int) -> MissionTrack:
    """Step `autopilot` up to control step until_step, applying each command before the step it names."""
    todo = sorted(commands, key=lambda c: c.step)  # stable: same-step commands keep their order
    if todo and todo[0].step < autopilot.steps:
        raise ValueError(f"command {todo[0].name!r} is for step {todo[0].step}, the autopilot is at step "
                         f"{autopilot.steps}")
    core, g = autopilot.core, autopilot.guidance
    n = max(int(until_step) - autopilot.steps, 0)
    t = np.zeros(n)
    pt, pe = np.zeros((n, 3)), np.zeros((n, 3))
    h = np.zeros(n)
    armed = np.zeros(n, dtype=bool)
    seq = np.zeros(n, dtype=int)
    modes: list[str] = []
    j = 0
    for i in range(n):
        k = autopilot.steps
        while j < len(todo) and todo[j].step == k:
            autopilot.apply(todo[j])
            j += 1
        autopilot.control_step()
        p = core.pos_ref_enu
        t[i] = core.t
        pt[i] = p
        pe[i] = core.est.pos
        h[i] = p[2] - float(core.terrain.height(p[0], p[1]))
        armed[i] = autopilot.armed
        seq[i] = g.current_seq
        modes.append(g.mode)
        autopilot.physics_step()
        # the sensor records are not needed here: keep them short in a long flight
        if len(core.rtk_fixes) > 1000:
            del core.rtk_fixes[:-10]
        if len(core.rf_samples) > 1000:
            del core.rf_samples[:-10]
    if j < len(todo):
        logger.info("%d commands after step %d not applied", len(todo) - j, until_step)
    return MissionTrack(t, pt, pe, h, armed, tuple(modes), seq)


def fly_mission(autopilot: Autopilot, legs: list[Leg], *, max_time_s: float = 3600.0,
                start_step: int = 0) -> MissionTrack:
    """Upload `legs`, arm and start the mission at start_step, fly until it has landed and disarmed (or
    max_time_s [s] of simulated time); the offline counterpart of a bench flight through MAVLink."""
    commands = [Command(start_step, "set_mission", (list(legs),)), Command(start_step, "set_mode", ("MISSION",)),
                Command(start_step, "arm", (False,))]
    dt = autopilot.core.dt
    chunk = int(math.ceil(10.0 / dt))
    end = int(math.ceil(max_time_s / dt))
    parts: list[MissionTrack] = []
    flown = False
    while autopilot.steps < end:
        tr = fly_commands(autopilot, commands, min(autopilot.steps + chunk, end))
        commands = []
        parts.append(tr)
        flown = flown or bool(tr.armed.any())
        if flown and not autopilot.armed and autopilot.guidance.landed:
            break
    return MissionTrack(np.concatenate([p.t for p in parts]), np.concatenate([p.pos_true_enu for p in parts]),
                        np.concatenate([p.pos_est_enu for p in parts]), np.concatenate([p.h_agl_true for p in parts]),
                        np.concatenate([p.armed for p in parts]), sum((p.mode for p in parts), ()),
                        np.concatenate([p.mission_seq for p in parts]))
