"""Data-link-loss failsafe of the twin, as PX4's COM_DL_LOSS_T / NAV_DLL_ACT.

The link counts as lost once a peer has been heard at least once and then nothing valid has been heard from any
peer for COM_DL_LOSS_T seconds of *simulated* time (the clock the flight core and guidance run on; PX4 SITL in
lockstep also times out on the simulation clock): at SPEEDUP K a client sending 1 Hz wall heartbeats is heard
every K simulated seconds, so keep COM_DL_LOSS_T above K. While armed and flying, a loss applies NAV_DLL_ACT
once (0 disabled, 1 hold, 2 return, 3 land; PX4's 5 terminate and 6 disarm are flown as land here) unless the
vehicle is already landing. When the link comes back nothing is restored: the vehicle keeps the failsafe mode
and simply accepts commands again.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from hil.twin.params import ParamTable

logger = logging.getLogger(__name__)

DLL_DISABLED, DLL_HOLD, DLL_RETURN, DLL_LAND = 0, 1, 2, 3
ACTION_NAMES = {DLL_HOLD: "hold", DLL_RETURN: "return", DLL_LAND: "land"}


@dataclass(frozen=True)
class FailsafeEvent:
    """What the vehicle must do: action (DLL_HOLD/RETURN/LAND, or None for a plain announcement) and the text."""

    action: int | None
    text: str


class DataLinkFailsafe:
    """Tracks the last time a peer was heard and decides the data-link-loss action (call update once a loop)."""

    def __init__(self, params: ParamTable) -> None:
        """params: the vehicle's table holding COM_DL_LOSS_T [s] and NAV_DLL_ACT."""
        self.params = params
        self.last_heard: float | None = None  # simulated time [s] of the last valid message, None: never
        self.lost = False
        self.triggered = False  # the action was applied during the current loss

    def heard(self, t: float) -> None:
        """A valid message from a peer arrived at simulated time t [s]."""
        self.last_heard = t if self.last_heard is None else max(self.last_heard, t)

    def timeout_s(self) -> float:
        """COM_DL_LOSS_T [s] (at least 0.1 s)."""
        v = float(self.params.get("COM_DL_LOSS_T"))
        return max(v, 0.1) if math.isfinite(v) else 10.0

    def update(self, t: float, flying: bool, landing: bool) -> FailsafeEvent | None:
        """At simulated time t [s], with the vehicle armed and in the air (flying) or already landing: the event
        to act on and announce, if any."""
        if self.last_heard is None:
            return None
        silent = t - self.last_heard
        if not self.lost:
            if silent <= self.timeout_s():
                return None
            self.lost, self.triggered = True, False
            logger.warning("data link lost (%.1f s without a message)", silent)
        elif silent <= self.timeout_s():
            self.lost = False
            logger.info("data link regained")
            return FailsafeEvent(None, "Data link regained")
        if self.triggered or not flying:
            return None
        self.triggered = True
        act = int(self.params.get("NAV_DLL_ACT"))
        if act == DLL_DISABLED:
            return None
        if landing:
            return FailsafeEvent(None, "Data link lost, already landing")
        if act not in ACTION_NAMES:
            logger.warning("NAV_DLL_ACT=%d not simulated: landing instead", act)
            act = DLL_LAND
        return FailsafeEvent(act, f"Failsafe: data link lost, {ACTION_NAMES[act]}")
