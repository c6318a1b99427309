"""Peak Signal to Clutter Ratio (seed 000 eq. 8, seed 001 eq. 4) of one target in a horizontal image slice.

PSCR [dB] = 10 log10( max_{A_t} |rho(x, y, z_t)|^2 / ((1 / N_c) sum_{A_c} |rho(x, y, z_t)|^2) ).
A_t: the pixels whose centres lie in the target's footprint rectangle (Target.footprint_half_extents, seed 001:
"a rectangle centred at the target"); at least the pixel nearest the target centre. A_c: the pixels of the
clutter square (1 m x 1 m by default) centred on the target that are not in A_t (seed 001: A_t and A_c are "the
pixels corresponding to the target and to the clutter") and, when the image has a support mask, are supported;
N_c their number. Slice z_t: given explicitly, or by `z_mode`: "peak" (default) = the slice with the largest
|rho|^2 inside A_t among those within the target's vertical extent +- z_margin (seed 000 shows each target
"at the depth at which it is detected"), or "depth" = the slice nearest -target.depth.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from gprsar.image import Image3D
from gprsar.scene import Target

ZMode = Literal["peak", "depth"]


def _regions(image: Image3D, target: Target, clutter_size: float, exclude_target: bool):
    hx, hy = target.footprint_half_extents()
    dx = np.asarray(image.x)[:, None] - target.x
    dy = np.asarray(image.y)[None, :] - target.y
    eps = 1e-9
    a_t = (np.abs(dx) <= hx + eps) & (np.abs(dy) <= hy + eps)
    if not a_t.any():
        i, j = int(np.argmin(np.abs(dx[:, 0]))), int(np.argmin(np.abs(dy[0, :])))
        a_t[i, j] = True
    a_c = (np.abs(dx) <= clutter_size / 2 + eps) & (np.abs(dy) <= clutter_size / 2 + eps)
    if exclude_target:
        a_c &= ~a_t
    if image.mask is not None:
        a_c &= np.asarray(image.mask, dtype=bool)
    return a_t, a_c


def pscr_details(image: Image3D, target: Target, clutter_size: float = 1.0, z_target: float | None = None, *,
                 z_mode: ZMode = "peak", z_margin: float = 0.04, exclude_target: bool = True) -> dict:
    """PSCR [dB] with what it was computed from: slice height z_t [m], peak and mean clutter power, pixel counts."""
    if not clutter_size > 0.0:
        raise ValueError(f"clutter_size must be > 0 (got {clutter_size})")
    if z_mode not in ("peak", "depth"):
        raise ValueError(f"z_mode must be 'peak' or 'depth' (got {z_mode!r})")
    data = np.asarray(image.data)
    if data.shape != (np.size(image.x), np.size(image.y), np.size(image.z)):
        raise ValueError(f"image.data shape {data.shape} does not match its axes")
    a_t, a_c = _regions(image, target, clutter_size, exclude_target)
    if not a_c.any():
        raise ValueError(f"no clutter pixels around target {target.label!r} (is it outside the image?)")
    z_axis = np.asarray(image.z)
    if z_target is not None:
        k = image.slice_index(z_target)
    elif z_mode == "depth":
        k = image.slice_index(-target.depth)
    else:
        z_top, z_bot = -target.depth, -(target.depth + target.vertical_extent())
        ks = np.flatnonzero((z_axis <= z_top + z_margin) & (z_axis >= z_bot - z_margin))
        if ks.size == 0:
            k = image.slice_index(-target.depth)
        else:
            peaks = [np.max(np.abs(data[:, :, kk][a_t]) ** 2) for kk in ks]
            k = int(ks[int(np.argmax(peaks))])
    power = np.abs(data[:, :, k]).astype(np.float64) ** 2
    peak = float(power[a_t].max())
    clutter = float(power[a_c].mean())
    with np.errstate(divide="ignore"):
        db = float(10.0 * np.log10(peak / clutter)) if clutter > 0 else float("inf")
    return {"pscr_db": db, "z_t": float(z_axis[k]), "slice": k, "peak_power": peak, "clutter_power": clutter,
            "n_target": int(a_t.sum()), "n_clutter": int(a_c.sum())}


def pscr_db(image: Image3D, target: Target, clutter_size: float = 1.0, z_target: float | None = None,
            **kwargs) -> float:
    """PSCR [dB] of `target` in `image`; clutter square side clutter_size [m]; slice z_target [m] or chosen by z_mode."""
    return pscr_details(image, target, clutter_size, z_target, **kwargs)["pscr_db"]
