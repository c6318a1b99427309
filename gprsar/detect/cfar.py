"""Cell-averaging CFAR on each horizontal slice of the image, square-law statistic |image|^2.

For a cell under test with power P = |rho|^2 and N training cells (a square ring of half width guard + train
around a (2 guard + 1)^2 guard square), the detector declares a hit when P > alpha Z / N, Z = sum of the
training powers. With complex Gaussian noise of power s^2, P and each training power are exponential, Z is
Gamma(N, s^2), and Pfa = E[exp(-alpha Z / (N s^2))] = (1 + alpha / N)^(-N), so
alpha = N (Pfa^(-1/N) - 1). At the slice edges and next to unsupported pixels (image.mask False) the ring is
cut: N is counted per cell and alpha follows it, so the design Pfa holds there too.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import uniform_filter

from gprsar.image import Image3D


def cfar_alpha(pfa: float | np.ndarray, n_train: np.ndarray | int) -> np.ndarray:
    """Threshold factor alpha [-] of square-law CA-CFAR for design false-alarm probability pfa and N training cells."""
    pfa = np.asarray(pfa, dtype=np.float64)
    if np.any(~(pfa > 0.0)) or np.any(~(pfa < 1.0)):
        raise ValueError(f"pfa must lie in (0, 1) (got {pfa})")
    n = np.asarray(n_train, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(n > 0, n * (pfa ** (-1.0 / np.maximum(n, 1.0)) - 1.0), np.inf)


def _window_sum(a: np.ndarray, half: int) -> np.ndarray:
    """Sum over the (2 half + 1)^2 square around each pixel of each slice, zeros outside the slice."""
    size = 2 * half + 1
    return uniform_filter(a, size=(size, size, 1), mode="constant", cval=0.0) * float(size * size)


def cfar_statistic(image: Image3D, guard: int, train: int) -> tuple[np.ndarray, np.ndarray]:
    """(P / mean training power, N training cells) per voxel, both [nx, ny, nz]; unsupported voxels give ratio 0."""
    if not (isinstance(guard, (int, np.integer)) and isinstance(train, (int, np.integer))):
        raise ValueError(f"guard and train must be integers (got {guard!r}, {train!r})")
    if guard < 0 or train < 1:
        raise ValueError(f"need guard >= 0 and train >= 1 cells (got guard={guard}, train={train})")
    data = np.asarray(image.data)
    if data.ndim != 3:
        raise ValueError(f"image.data must be [nx, ny, nz] (got shape {data.shape})")
    power = np.abs(data).astype(np.float64) ** 2
    support = np.ones(data.shape[:2], dtype=bool) if image.mask is None else np.asarray(image.mask, dtype=bool)
    if support.shape != data.shape[:2]:
        raise ValueError(f"image.mask must be [nx, ny] = {data.shape[:2]} (got {support.shape})")
    sup = np.broadcast_to(support[:, :, None], data.shape).astype(np.float64)
    power *= sup
    outer, inner = guard + train, guard
    z_sum = _window_sum(power, outer) - _window_sum(power, inner)
    n_train = np.rint(_window_sum(sup, outer) - _window_sum(sup, inner))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where((n_train > 0) & (z_sum > 0), power * n_train / z_sum, 0.0)
    ratio[~np.broadcast_to(support[:, :, None], data.shape)] = 0.0
    return ratio, n_train


def cfar_detect(image: Image3D, pfa: float, guard: int, train: int) -> np.ndarray:
    """CA-CFAR hits bool [nx, ny, nz] on each z slice of |image|^2 at design false-alarm probability pfa."""
    ratio, n_train = cfar_statistic(image, guard, train)
    return ratio > cfar_alpha(pfa, n_train)
