"""MAVLink's integer positions (lat, lon in degE7) in local ENU around home, through the project's one geodesy."""

from __future__ import annotations

import numpy as np

from gprsar.geodesy import GeoPoint, wgs84_to_enu


def item_enu(lat_e7: int, lon_e7: int, alt_m: float, home: GeoPoint) -> tuple[float, float, float]:
    """Local ENU (east, north, up) [m] of a point at lat/lon [degE7] and altitude [m], origin home."""
    e, n, u = wgs84_to_enu(np.array([lat_e7 * 1e-7, lon_e7 * 1e-7, alt_m]), home)
    return float(e), float(n), float(u)
