"""Serial link budget: bits per second the A-scan stream needs at 8N1 (10 line bits per byte) vs the baud rate.

The 3 x 4 array (12 channels x 512 int16 every 280 ms) needs 438.9 kbit/s for the samples alone and 469.7 kbit/s
with the 72 bytes of framing per A-scan: 51 % of the default 921,600 baud. `check_link_budget` refuses a
configuration that would use more than `max_utilisation` (default 0.8) of the line, leaving room for control
replies, status reports and a sender that is not perfectly paced.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from hil.radar.frame_format import ASCAN, OVERHEAD, frame_size
from hil.radar.settings import RadarSettings

logger = logging.getLogger(__name__)

DEFAULT_BAUD = 921_600  # the bench's serial rate [bit/s]
BITS_PER_BYTE = 10  # 8N1: start bit + 8 data bits + stop bit
MAX_UTILISATION = 0.8  # largest share of the line the A-scan stream may take [-]
STANDARD_BAUDS = (115_200, 230_400, 460_800, 921_600, 1_000_000, 1_500_000, 2_000_000, 3_000_000)


class LinkBudgetError(ValueError):
    """The configured frame rate does not fit the serial link's baud rate."""


@dataclass(frozen=True)
class LinkBudget:
    """Rates of one configuration on one line [bit/s], and the share of the line it takes."""

    frames_per_second: float  # A-scan frames per second [1/s]
    frame_bytes: int  # bytes per frame on the wire [B]
    payload_bit_rate: float  # samples only, at BITS_PER_BYTE [bit/s]
    line_bit_rate: float  # whole frames, at BITS_PER_BYTE [bit/s]
    baud: int  # [bit/s]

    @property
    def utilisation(self) -> float:
        """line_bit_rate / baud [-]."""
        return self.line_bit_rate / self.baud

    @property
    def overhead_bytes(self) -> int:
        """Framing bytes per A-scan (header, A-scan header, CRC) [B]."""
        return OVERHEAD + ASCAN.size


def link_budget(settings: RadarSettings, baud: int = DEFAULT_BAUD) -> LinkBudget:
    """Bit rates [bit/s] of `settings`' A-scan stream on a `baud` [bit/s] 8N1 line."""
    if baud <= 0:
        raise ValueError(f"baud {baud} must be > 0")
    fps = settings.frames_per_second
    nbytes = frame_size(settings.n_samples, settings.sample_format)
    payload = settings.n_samples * settings.sample_format.size
    return LinkBudget(fps, nbytes, fps * payload * BITS_PER_BYTE, fps * nbytes * BITS_PER_BYTE, int(baud))


def check_link_budget(settings: RadarSettings, baud: int = DEFAULT_BAUD,
                      max_utilisation: float = MAX_UTILISATION) -> LinkBudget:
    """Return the budget, or raise LinkBudgetError if the stream needs more than max_utilisation of `baud`."""
    b = link_budget(settings, baud)
    if b.utilisation > max_utilisation:
        need = b.line_bit_rate / max_utilisation
        fits = [r for r in STANDARD_BAUDS if r >= need]
        hint = f"use >= {fits[0]} baud" if fits else "no standard baud rate carries it: fewer samples or int16"
        raise LinkBudgetError(
            f"{len(settings.channels)} channels x {settings.n_samples} {settings.sample_format.name} every "
            f"{settings.cycle_period_us / 1e3:g} ms need {b.line_bit_rate / 1e3:.1f} kbit/s "
            f"({b.frames_per_second:.1f} frames/s x {b.frame_bytes} B x {BITS_PER_BYTE} bit), "
            f"{b.utilisation:.0%} of {baud} baud; at most {max_utilisation:.0%} allowed: {hint} "
            f"or a longer cycle period")
    logger.debug("link budget: %.1f kbit/s of %d baud (%.0f %%)", b.line_bit_rate / 1e3, baud, 100 * b.utilisation)
    return b


def recommended_baud(settings: RadarSettings, max_utilisation: float = MAX_UTILISATION) -> int:
    """Smallest standard baud rate [bit/s] that carries `settings` within max_utilisation."""
    for rate in STANDARD_BAUDS:
        if link_budget(settings, rate).utilisation <= max_utilisation:
            return rate
    raise LinkBudgetError(f"no standard baud rate up to {STANDARD_BAUDS[-1]} carries this configuration")
