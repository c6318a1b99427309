"""What the radar is asked to acquire: samples, sample format, switching cycle and channel order (hil/PROTOCOL.md).

`SampleFormat` says how samples are encoded, `SampleKind` what they are (impulse response or raw M-sequence).
`RadarSettings` is the content of a CONFIGURE message and of the settings block of a STATUS_REPORT.
`settings_for_preset` builds it from the array presets of `gprsar.radar.array_presets` (channel order = the
switching sequence, two channels per step for the radar module's two receive ports) and `gprsar.radar.RadarConfig`
(samples, sample interval, time zero), so the bench and the simulator share one definition of the array.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from gprsar.radar.array_presets import array_preset
from gprsar.radar.config import RadarConfig


class SampleFormat(IntEnum):
    """Sample encoding of an A-scan payload (little-endian on the wire)."""

    INT16 = 1
    INT32 = 2
    FLOAT32 = 3

    @property
    def dtype(self) -> np.dtype:
        """The little-endian NumPy dtype of one sample."""
        return _DTYPES[self._value_]

    @property
    def size(self) -> int:
        """Bytes per sample [B]."""
        return _DTYPES[self._value_].itemsize


_DTYPES = {1: np.dtype("<i2"), 2: np.dtype("<i4"), 3: np.dtype("<f4")}


class SampleKind(IntEnum):
    """What an A-scan's samples are: the impulse response after early preprocessing, or raw receiver samples."""

    IMPULSE_RESPONSE = 0  # correlated with the M-sequence (what the processing chain images)
    RAW_MSEQUENCE = 1  # raw M-sequence receiver samples, before correlation (early preprocessing on the bench)


@dataclass(frozen=True)
class RadarSettings:
    """Acquisition settings: `channels` in acquisition order, `channels_per_step` of them recorded per step.

    Step k of a cycle records channels[k * channels_per_step : (k + 1) * channels_per_step]; one cycle (all steps)
    takes `cycle_period_us` microseconds of the radar clock. tx / rx indices are 0-based (TX1 = 0, RX1 = 0).
    """

    n_samples: int = 512  # samples per A-scan [-]
    sample_format: SampleFormat = SampleFormat.INT16
    cycle_period_us: int = 280_000  # one full switching cycle [us]
    channels: tuple[tuple[int, int], ...] = field(default_factory=lambda: ARRAY_3X4_CHANNELS)
    channels_per_step: int = 2  # channels recorded together in one step (the module's receive ports) [-]
    sample_interval_ps: float = 50.0  # time between samples [ps]
    time_zero_ps: float = 0.0  # time of sample 0 after the trigger [ps]
    sample_kind: SampleKind = SampleKind.IMPULSE_RESPONSE  # what the A-scans carry

    def __post_init__(self) -> None:
        object.__setattr__(self, "sample_format", SampleFormat(self.sample_format))
        object.__setattr__(self, "sample_kind", SampleKind(self.sample_kind))
        object.__setattr__(self, "channels", tuple((int(t), int(r)) for t, r in self.channels))
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming every field out of its range (wire limits of hil/PROTOCOL.md)."""
        problems = []
        if not 1 <= self.n_samples <= 65_535:
            problems.append(f"n_samples {self.n_samples} not in [1, 65535]")
        if not 1 <= self.cycle_period_us <= 0xFFFF_FFFF:
            problems.append(f"cycle_period_us {self.cycle_period_us} not in [1, 2^32 - 1]")
        if not 1 <= self.channels_per_step <= 255:
            problems.append(f"channels_per_step {self.channels_per_step} not in [1, 255]")
        if not self.channels or len(self.channels) > 65_535:
            problems.append(f"{len(self.channels)} channels, expected 1..65535")
        elif 1 <= self.channels_per_step and len(self.channels) % self.channels_per_step:
            problems.append(f"{len(self.channels)} channels is not a multiple of channels_per_step "
                            f"{self.channels_per_step}")
        if any(not (0 <= t <= 255 and 0 <= r <= 255) for t, r in self.channels):
            problems.append("tx / rx indices must be in [0, 255]")
        if len(set(self.channels)) != len(self.channels):
            problems.append("a channel (tx, rx) appears twice")
        if not (np.isfinite(self.sample_interval_ps) and self.sample_interval_ps > 0):
            problems.append(f"sample_interval_ps {self.sample_interval_ps} must be finite and > 0")
        if not np.isfinite(self.time_zero_ps):
            problems.append(f"time_zero_ps {self.time_zero_ps} must be finite")
        if problems:
            raise ValueError("invalid radar settings: " + "; ".join(problems))

    @property
    def n_steps(self) -> int:
        """Steps per switching cycle [-]."""
        return len(self.channels) // self.channels_per_step

    @property
    def step_period_us(self) -> float:
        """Time of one acquisition step [us]."""
        return self.cycle_period_us / self.n_steps

    @property
    def frames_per_second(self) -> float:
        """A-scan frames (one per channel) per second of radar time [1/s]."""
        return len(self.channels) * 1e6 / self.cycle_period_us

    def step_channels(self, step: int) -> tuple[tuple[int, int], ...]:
        """The (tx, rx) channels recorded in `step` (0-based)."""
        k = self.channels_per_step
        return self.channels[step * k:(step + 1) * k]


def _channels_of(name: str) -> tuple[tuple[int, int], ...]:
    geo = array_preset(name)
    return tuple((int(geo.channels[c, 0]), int(geo.channels[c, 1])) for step in geo.steps for c in step)


# TX1-RX1,RX3 / TX2-RX1,RX3 / TX3-RX1,RX3 / TX1-RX2,RX4 / TX2-RX2,RX4 / TX3-RX2,RX4 (seed 001 Sec. II-A), 0-based
ARRAY_3X4_CHANNELS = _channels_of("array-3x4")


def settings_for_preset(name: str = "array-3x4", radar: RadarConfig | None = None,
                        sample_format: SampleFormat = SampleFormat.INT16,
                        sample_kind: SampleKind = SampleKind.IMPULSE_RESPONSE) -> RadarSettings:
    """Settings of array preset `name` with the samples, interval [ps] and time zero [ps] of `radar`."""
    geo = array_preset(name)
    radar = radar or RadarConfig()
    per_step = {len(s) for s in geo.steps}
    if len(per_step) != 1:
        raise ValueError(f"preset {name!r}: steps record different numbers of channels")
    return RadarSettings(
        n_samples=radar.n_samples, sample_format=sample_format,
        cycle_period_us=int(round(geo.cycle_duration * 1e6)), channels=_channels_of(name),
        channels_per_step=per_step.pop(), sample_interval_ps=radar.dt * 1e12, time_zero_ps=radar.t0 * 1e12,
        sample_kind=sample_kind)
