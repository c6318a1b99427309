"""Local ENU <-> WGS84 around a home point (metres, degrees), via pymap3d's local tangent plane.

The local ENU frame of the simulation has its origin at the home point on the ellipsoid-referenced home
altitude: ENU z = 0 there. pymap3d converts exactly through ECEF on the WGS84 ellipsoid (no flat-earth
approximation), so survey-sized areas round-trip to well below a millimetre.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d


@dataclass(frozen=True)
class GeoPoint:
    """A WGS84 position: latitude and longitude [deg], altitude above the ellipsoid / AMSL [m]."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def __post_init__(self) -> None:
        if not -90.0 <= self.lat_deg <= 90.0:
            raise ValueError(f"latitude must be in [-90, 90] deg, got {self.lat_deg}")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError(f"longitude must be in [-180, 180] deg, got {self.lon_deg}")
        if not np.isfinite(self.alt_m):
            raise ValueError(f"altitude must be finite, got {self.alt_m}")


# Default home of the CLIs: a nominal point in the Madrid region (the seed 001 flights were north of Madrid).
DEFAULT_HOME = GeoPoint(40.65, -3.70, 700.0)


def enu_to_wgs84(pos_enu: np.ndarray, home: GeoPoint) -> np.ndarray:
    """ENU positions [..., 3] m around `home` -> [..., 3] (lat deg, lon deg, alt m)."""
    p = np.asarray(pos_enu, dtype=np.float64)
    if p.shape[-1] != 3:
        raise ValueError(f"pos_enu must have a last axis of 3 (e, n, u), got shape {p.shape}")
    lat, lon, alt = pymap3d.enu2geodetic(p[..., 0], p[..., 1], p[..., 2], home.lat_deg, home.lon_deg, home.alt_m)
    return np.stack([np.asarray(lat), np.asarray(lon), np.asarray(alt)], axis=-1)


def wgs84_to_enu(lla: np.ndarray, home: GeoPoint) -> np.ndarray:
    """WGS84 positions [..., 3] (lat deg, lon deg, alt m) -> ENU [..., 3] m around `home`."""
    q = np.asarray(lla, dtype=np.float64)
    if q.shape[-1] != 3:
        raise ValueError(f"lla must have a last axis of 3 (lat, lon, alt), got shape {q.shape}")
    if np.any(np.abs(q[..., 0]) > 90.0) or np.any(np.abs(q[..., 1]) > 180.0):
        raise ValueError("latitude must be in [-90, 90] deg and longitude in [-180, 180] deg")
    e, n, u = pymap3d.geodetic2enu(q[..., 0], q[..., 1], q[..., 2], home.lat_deg, home.lon_deg, home.alt_m)
    return np.stack([np.asarray(e), np.asarray(n), np.asarray(u)], axis=-1)
