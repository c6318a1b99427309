"""The one geodetic conversion of the bench side: item / telemetry lat, lon (degE7) -> local ENU around home."""

from __future__ import annotations

from dataclasses import dataclass

import pymap3d


@dataclass(frozen=True)
class Home:
    """Home / local-origin position: latitude, longitude [deg], altitude [m above the WGS84 ellipsoid]."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0


def item_enu(lat_e7: int, lon_e7: int, alt_m: float, home: Home) -> tuple[float, float, float]:
    """Local ENU (east, north, up) [m] of a point at lat/lon [degE7] and ellipsoidal altitude [m], origin home."""
    e, n, u = pymap3d.geodetic2enu(lat_e7 * 1e-7, lon_e7 * 1e-7, alt_m, home.lat_deg, home.lon_deg, home.alt_m)
    return float(e), float(n), float(u)
