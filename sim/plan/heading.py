"""Yaw on the sweeps: the one spelling, default and check of the heading choice (planner, twin, scenarios).

"fixed": the nose keeps one direction (+y, north) on every sweep, the vehicle flies forward and backward;
"nose-forward": the nose points along the flight direction, so the vehicle turns 180 deg at every reversal and
the across-track order of the channels' CMPs flips between forward and backward sweeps. The default is "fixed",
the scenarios' [flight] heading default (the regression baseline flies it). `sim.flight` imports this too.
"""

from __future__ import annotations

from typing import Literal, get_args

Heading = Literal["fixed", "nose-forward"]
HEADINGS: tuple[str, ...] = get_args(Heading)  # ("fixed", "nose-forward")
DEFAULT_HEADING: Heading = "fixed"


def check_heading(heading: str) -> Heading:
    """`heading` itself when it is one of HEADINGS (no unit: a yaw policy); raise ValueError otherwise."""
    if heading not in HEADINGS:
        raise ValueError(f"heading must be one of {', '.join(map(repr, HEADINGS))}, got {heading!r}")
    return heading  # type: ignore[return-value]
