"""Closed-form relations of the air-soil interface that the forward model and the imaging chain share.

Neutral ground below both: `gprsar.forward` (the synthetic data) and `gprsar.chain` (the imaging) keep their
own refraction solvers apart on purpose, so that the forward model is never validated with the chain's code;
a one-line textbook formula such as the critical angle has no solver in it to cross-check, so it lives here
once. Like `gprsar.scene` (which holds the constants), this module imports nothing of either package.
"""

from __future__ import annotations

import math


def critical_angle(eps_r: float) -> float:
    """Critical angle [rad] in the soil of relative permittivity eps_r > 1 (seed 000 eq. 2): asin(1 / sqrt(eps_r))."""
    if not eps_r > 1.0:
        raise ValueError(f"critical angle needs eps_r > 1, got {eps_r}")
    return math.asin(1.0 / math.sqrt(eps_r))
