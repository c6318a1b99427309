"""One-way travel times through a flat air-soil interface (Snell/Fermat), exact and tabulated.

An antenna at height h > 0 above the flat surface z = 0 and an image point at height z (z <= 0 below the
surface, z < h above it) at horizontal distance rho: below the surface the ray refracts at the interface point
that minimises the Fermat time t(r) = sqrt(h^2 + r^2) / c + n sqrt(z^2 + (rho - r)^2) / c (n = sqrt(eps_r)),
above it the ray is straight in air. `refraction_offset` (the chain's one bisection solver of this refraction
point; the height shift's refraction geometry uses it too) finds r, `one_way_time_exact` gives the time for any
array of points; the `RefractionTable` stores it on a (h, rho, z) grid, with z the image's own depth axis, so that backprojection
only interpolates in (h, rho) (bilinear, error well under a picosecond for the default steps).
The forward model (`gprsar.forward.refraction`) solves the same refraction with its own code on purpose (ray
parameter, Newton): the forward model must not be validated with the chain's code, so this solver is never
shared with it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gprsar.scene import C0

_BISECTION_STEPS = 50  # the bracket [0, rho] shrinks to rho / 2**50 (~1e-15 m); time errors are 2nd order in it


def refraction_offset(h: np.ndarray | float, d: np.ndarray | float, dist: np.ndarray | float, eps_r: float,
                      iters: int = 60) -> np.ndarray:
    """Horizontal distance [m] from the antenna foot to the refraction point (Snell, seed 000 eq. 1).

    h: antenna height above the interface [m], d: scatterer depth below it [m] (>= 0), dist: horizontal antenna
    to scatterer distance [m] (sign ignored); vectorised bisection on x in [0, |dist|] of the Fermat derivative
    x / R_air - sqrt(eps_r) (|dist| - x) / R_soil, which increases in x; the bracket shrinks to |dist| / 2**iters.
    """
    if not eps_r >= 1.0:
        raise ValueError(f"eps_r must be >= 1, got {eps_r}")
    h, d, dist = np.broadcast_arrays(np.asarray(h, float), np.asarray(d, float), np.abs(np.asarray(dist, float)))
    n = math.sqrt(eps_r)
    lo = np.zeros(h.shape)
    hi = dist.copy()
    for _ in range(iters):
        x = 0.5 * (lo + hi)
        g = x / np.hypot(x, h) - n * (dist - x) / np.maximum(np.hypot(dist - x, d), 1e-300)
        pos = g > 0
        hi = np.where(pos, x, hi)
        lo = np.where(pos, lo, x)
    return 0.5 * (lo + hi)


def one_way_time_exact(rho: np.ndarray | float, h: np.ndarray | float, z: np.ndarray | float,
                       eps_r: float) -> np.ndarray:
    """Exact one-way time [s] from an antenna at height h [m] to a point at height z [m], horizontal distance rho [m]."""
    if not eps_r >= 1.0:
        raise ValueError(f"eps_r must be >= 1 (got {eps_r})")
    rho, h, z = np.broadcast_arrays(np.abs(np.asarray(rho, dtype=np.float64)),
                                    np.asarray(h, dtype=np.float64), np.asarray(z, dtype=np.float64))
    if np.any(h <= 0.0):
        raise ValueError("antenna height h must be > 0 (antennas above the surface z = 0)")
    if np.any(z >= h):
        raise ValueError("image point height z must be below the antenna height h")
    n = np.sqrt(eps_r)
    d = np.maximum(-z, 0.0)  # depth below the surface (0 for points above it)
    r = refraction_offset(h, d, rho, eps_r, iters=_BISECTION_STEPS)
    t_soil = (np.hypot(h, r) + n * np.hypot(d, rho - r)) / C0
    t_air = np.hypot(rho, h - z) / C0  # straight path for points at or above the surface
    return np.where(z < 0.0, t_soil, t_air)


@dataclass(frozen=True)
class RefractionTable:
    """One-way times [s] on a grid: heights h0 + dh * i [m], distances drho * j [m], and the given z nodes [m]."""

    eps_r: float
    h0: float  # first tabulated antenna height [m]
    dh: float  # height step [m]
    drho: float  # horizontal-distance step [m]; rho grid starts at 0
    z: np.ndarray  # [nz] image heights [m] (<= 0 below the surface)
    times: np.ndarray  # float64 [nh, nrho, nz] one-way times [s]

    @classmethod
    def build(cls, eps_r: float, rho_max: float, h_min: float, h_max: float, z: np.ndarray,
              drho: float = 0.005, dh: float = 0.01) -> "RefractionTable":
        """Tabulate the exact times for rho in [0, rho_max], h in [h_min, h_max] [m] and the z nodes [m]."""
        z = np.asarray(z, dtype=np.float64).ravel()
        if z.size == 0:
            raise ValueError("z must hold at least one image height")
        if not (drho > 0.0 and dh > 0.0):
            raise ValueError(f"table steps must be > 0 (drho={drho}, dh={dh})")
        if not (rho_max >= 0.0 and np.isfinite(rho_max)):
            raise ValueError(f"rho_max must be finite and >= 0 (got {rho_max})")
        if not (0.0 < h_min <= h_max and np.isfinite(h_max)):
            raise ValueError(f"need 0 < h_min <= h_max (got h_min={h_min}, h_max={h_max})")
        if np.max(z) >= h_min:
            raise ValueError(f"image heights must lie below the lowest antenna (max z={np.max(z)}, h_min={h_min})")
        nrho = int(np.ceil(rho_max / drho)) + 2  # one spare node so bilinear lookups at rho_max stay inside
        nh = int(np.ceil((h_max - h_min) / dh)) + 2
        hs = h_min + dh * np.arange(nh)
        rhos = drho * np.arange(nrho)
        times = one_way_time_exact(rhos[None, :, None], hs[:, None, None], z[None, None, :], eps_r)
        return cls(eps_r=float(eps_r), h0=float(h_min), dh=float(dh), drho=float(drho), z=z, times=times)

    @property
    def rho_max(self) -> float:
        """Largest distance [m] that bilinear lookups can serve."""
        return self.drho * (self.times.shape[1] - 1)

    @property
    def h_max(self) -> float:
        """Largest antenna height [m] that bilinear lookups can serve."""
        return self.h0 + self.dh * (self.times.shape[0] - 1)

    def one_way_time(self, rho: np.ndarray | float, h: np.ndarray | float, z: np.ndarray | float) -> np.ndarray:
        """Interpolated one-way time [s]: bilinear in (h, rho), linear in z between the z nodes (trilinear)."""
        rho, h, z = np.broadcast_arrays(np.abs(np.asarray(rho, dtype=np.float64)),
                                        np.asarray(h, dtype=np.float64), np.asarray(z, dtype=np.float64))
        if np.any(rho > self.rho_max) or np.any(h < self.h0) or np.any(h > self.h_max):
            raise ValueError(f"lookup outside the table (rho <= {self.rho_max:.3f} m, "
                             f"{self.h0:.3f} <= h <= {self.h_max:.3f} m)")
        zmin, zmax = float(np.min(self.z)), float(np.max(self.z))
        if np.any(z < zmin - 1e-12) or np.any(z > zmax + 1e-12):
            raise ValueError(f"z outside the tabulated nodes [{zmin}, {zmax}] m")
        fr = rho / self.drho
        ir = np.minimum(np.floor(fr).astype(np.int64), self.times.shape[1] - 2)
        fr -= ir
        fh = (h - self.h0) / self.dh
        ih = np.minimum(np.floor(fh).astype(np.int64), self.times.shape[0] - 2)
        fh -= ih
        order = np.argsort(self.z)
        zs = self.z[order]
        if zs.size == 1:
            k0 = k1 = np.zeros(z.shape, dtype=np.int64) + order[0]
            fz = np.zeros(z.shape)
        else:
            j = np.clip(np.searchsorted(zs, z, side="right") - 1, 0, zs.size - 2)
            fz = np.clip((z - zs[j]) / (zs[j + 1] - zs[j]), 0.0, 1.0)
            k0, k1 = order[j], order[j + 1]
        T = self.times

        def bilinear(k: np.ndarray) -> np.ndarray:
            return ((1 - fh) * ((1 - fr) * T[ih, ir, k] + fr * T[ih, ir + 1, k])
                    + fh * ((1 - fr) * T[ih + 1, ir, k] + fr * T[ih + 1, ir + 1, k]))

        return (1 - fz) * bilinear(k0) + fz * bilinear(k1)
