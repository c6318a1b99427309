"""Early stages for ground-coupled field recordings (converted with `gprtwin convert`): dewow, time zero, gain.

Band limitation (`early_preprocessing.band_limit`) and background removal (`average_subtraction`) are the
chain's own; these add what raw field traces need before them:
- `dewow`: subtract a running mean of `window` seconds (the slowly decaying "wow" of the receiver).
- `time_zero`: shift each trace so its first break (first sample reaching `fraction` of the trace's peak
  |amplitude|) lands at t = 0; returns the shifted traces and the picked times [s].
- `power_gain`: multiply by (t / t_ref)^power for t > 0 (spherical spreading and attenuation, t in s).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import uniform_filter1d


def dewow(samples: np.ndarray, dt: float, window: float) -> np.ndarray:
    """Traces [N, Ns] minus their running mean over `window` s (dt in s); float32."""
    x = np.asarray(samples, dtype=np.float64)
    k = max(int(round(window / dt)), 1)
    return (x - uniform_filter1d(x, size=k, axis=1, mode="nearest")).astype(np.float32)


def first_break(samples: np.ndarray, fraction: float = 0.3) -> np.ndarray:
    """Index of the first sample of each trace with |a| >= fraction * max |a| (int [N])."""
    a = np.abs(np.asarray(samples, dtype=np.float64))
    peak = a.max(axis=1, keepdims=True)
    return np.argmax(a >= fraction * np.maximum(peak, 1e-30), axis=1)


def time_zero(samples: np.ndarray, dt: float, t0: float, fraction: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    """(traces shifted so the median first break is at t = 0 on the t0 + k dt axis, first-break times [s])."""
    x = np.asarray(samples, dtype=np.float32)
    fb = first_break(x, fraction)
    t_fb = t0 + fb * dt
    shift = int(round(float(np.median(t_fb)) / dt))  # samples to move earlier
    out = np.zeros_like(x)
    if shift >= 0:
        out[:, :x.shape[1] - shift] = x[:, shift:]
    else:
        out[:, -shift:] = x[:, :shift]
    return out, t_fb


def power_gain(samples: np.ndarray, t_axis: np.ndarray, power: float = 1.0, t_ref: float | None = None) -> np.ndarray:
    """Traces times (t / t_ref)^power for t > 0 (0 before; t_ref default: the last time) [t in s]; float32."""
    t = np.asarray(t_axis, dtype=np.float64)
    ref = float(t[-1]) if t_ref is None else float(t_ref)
    g = np.where(t > 0, (np.clip(t, 0, None) / ref) ** power, 0.0)
    return (np.asarray(samples, dtype=np.float64) * g[None, :]).astype(np.float32)
