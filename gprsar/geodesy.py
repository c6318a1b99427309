"""Local ENU <-> WGS84 around a home point (metres, degrees), via pymap3d's local tangent plane.

The local ENU frame of the simulation has its origin at the home point on the ellipsoid-referenced home
altitude: ENU z = 0 there. pymap3d converts exactly through ECEF on the WGS84 ellipsoid (no flat-earth
approximation), so survey-sized areas round-trip to well below a millimetre.

`GeoReference` anchors a survey: the home point and a projected CRS (pyproj) for the exports; it is stored in the
root attributes of dataset.h5 and image.h5 (gprsar/DATASET.md, "Geodetic anchor").
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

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


# --- geodetic anchor of a survey: home point + projected CRS (pyproj) --------------------------------------------

LOCAL_TM = "local-tm"  # the default CRS name: a transverse Mercator centred at home (k0 = 1, no false origin)
GEO_ATTRS = ("home_lat_deg", "home_lon_deg", "home_alt_m", "crs", "crs_wkt")  # root attributes of the files


_WGS84_A = 6378137.0  # semi-major axis [m]
_WGS84_E2 = 6.69437999014e-3  # first eccentricity squared [-]


def local_tm_scale(home: GeoPoint) -> float:
    """Scale k0 of the local TM [-]: 1 + h / R (Gaussian radius at home), so map distances equal ENU ones at home.

    On the ellipsoid (k0 = 1) a 700 m high site would be shrunk by h / R = 1.1e-4 (1.1 mm per 10 m).
    """
    s2 = np.sin(np.radians(home.lat_deg)) ** 2
    r_gauss = _WGS84_A * np.sqrt(1.0 - _WGS84_E2) / (1.0 - _WGS84_E2 * s2)
    return float(1.0 + home.alt_m / r_gauss)


def local_tm_proj(home: GeoPoint) -> str:
    """PROJ string of the transverse Mercator centred at `home` (WGS-84, k0 = local_tm_scale, E = N = 0 there)."""
    return (f"+proj=tmerc +lat_0={home.lat_deg:.12f} +lon_0={home.lon_deg:.12f} +k_0={local_tm_scale(home):.15f} "
            "+x_0=0 +y_0=0 +datum=WGS84 +units=m +no_defs +type=crs")


def utm_epsg(home: GeoPoint) -> str:
    """The WGS-84 UTM zone of `home` as "EPSG:326zz" (north) or "EPSG:327zz" (south)."""
    zone = int((home.lon_deg + 180.0) // 6.0) % 60 + 1
    return f"EPSG:{(32600 if home.lat_deg >= 0.0 else 32700) + zone}"


@dataclass(frozen=True)
class GeoReference:
    """Where local ENU sits on the Earth: the home point (ENU origin) and the projected CRS of the exports.

    `crs` is "local-tm" (a transverse Mercator centred at home, scaled to the home height: its easting/northing
    equal ENU x/y to a few micrometres over a survey) or anything pyproj.CRS accepts that is projected in metres, e.g. "EPSG:32630".
    """

    home: GeoPoint
    crs: str = LOCAL_TM

    def __post_init__(self) -> None:
        pc = self.pyproj_crs()  # fail early on a bad name
        if not pc.is_projected:
            raise ValueError(f"CRS {self.crs!r} is not a projected CRS (easting/northing in metres)")

    def pyproj_crs(self) -> "pyproj.CRS":  # noqa: F821 - pyproj is imported lazily
        """The CRS as a pyproj.CRS."""
        import pyproj

        try:
            return pyproj.CRS.from_user_input(local_tm_proj(self.home) if self.crs == LOCAL_TM else self.crs)
        except pyproj.exceptions.CRSError as exc:
            raise ValueError(f"unknown CRS {self.crs!r}: {exc}") from None

    def with_crs(self, crs: str | None) -> "GeoReference":
        """The same home with another CRS ("utm" = the UTM zone of home; None = unchanged)."""
        if crs is None:
            return self
        return GeoReference(self.home, utm_epsg(self.home) if crs.lower() == "utm" else crs)

    def to_attrs(self) -> dict[str, float | str]:
        """HDF5 root attributes: home_lat_deg, home_lon_deg [deg], home_alt_m [m], crs (name), crs_wkt (WKT2)."""
        return {"home_lat_deg": float(self.home.lat_deg), "home_lon_deg": float(self.home.lon_deg),
                "home_alt_m": float(self.home.alt_m), "crs": self.crs, "crs_wkt": self.pyproj_crs().to_wkt()}

    @classmethod
    def from_attrs(cls, attrs: Mapping[str, Any]) -> "GeoReference | None":
        """The reference stored by to_attrs, or None for files written before the anchor existed."""
        if not all(k in attrs for k in ("home_lat_deg", "home_lon_deg")):
            return None
        home = GeoPoint(float(attrs["home_lat_deg"]), float(attrs["home_lon_deg"]), float(attrs.get("home_alt_m", 0.0)))
        crs = attrs.get("crs", LOCAL_TM)
        return cls(home, crs.decode() if isinstance(crs, bytes) else str(crs))

    def _transformer(self, inverse: bool = False) -> "pyproj.Transformer":  # noqa: F821
        import pyproj

        geo, proj = pyproj.CRS.from_epsg(4326), self.pyproj_crs()
        src, dst = (proj, geo) if inverse else (geo, proj)
        return pyproj.Transformer.from_crs(src, dst, always_xy=True)

    def enu_to_crs(self, pos_enu: np.ndarray) -> np.ndarray:
        """ENU [..., 3] m -> CRS [..., 3] (easting m, northing m, ellipsoidal height m), exact via WGS-84."""
        lla = enu_to_wgs84(pos_enu, self.home)
        e, n = self._transformer().transform(lla[..., 1], lla[..., 0])
        return np.stack([np.asarray(e, dtype=np.float64), np.asarray(n, dtype=np.float64), lla[..., 2]], axis=-1)

    def crs_to_enu(self, pos_crs: np.ndarray) -> np.ndarray:
        """CRS [..., 3] (easting m, northing m, ellipsoidal height m) -> ENU [..., 3] m around home."""
        q = np.asarray(pos_crs, dtype=np.float64)
        lon, lat = self._transformer(inverse=True).transform(q[..., 0], q[..., 1])
        return wgs84_to_enu(np.stack([np.asarray(lat), np.asarray(lon), q[..., 2]], axis=-1), self.home)

    def grid_convergence_deg(self) -> float:
        """Meridian (grid) convergence of the CRS at home [deg]: the angle from grid north to true north."""
        import pyproj

        return float(pyproj.Proj(self.pyproj_crs()).get_factors(self.home.lon_deg, self.home.lat_deg)
                     .meridian_convergence)

    def horizontal_affine(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float]:
        """Least-squares affine [2, 3] with (E, N) = A @ (x, y, 1) over the ENU box of x, y [m]; max residual [m].

        In UTM the ENU axes are rotated by the grid convergence and scaled by the point scale factor, both
        captured by the affine; the residual is the projection's curvature over the box (micrometres).
        """
        gx, gy = np.meshgrid(np.linspace(np.min(x), np.max(x), 5), np.linspace(np.min(y), np.max(y), 5))
        p = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=-1)
        en = self.enu_to_crs(p)[:, :2]
        design = np.column_stack([p[:, 0], p[:, 1], np.ones(len(p))])
        coef, *_ = np.linalg.lstsq(design, en, rcond=None)
        resid = float(np.max(np.linalg.norm(design @ coef - en, axis=1)))
        return coef.T, resid
