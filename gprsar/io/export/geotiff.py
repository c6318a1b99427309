"""Depth slices of the image as one multi-band GeoTIFF (rasterio): band k = |image| at z[k], in the run's CRS.

Rows run north to south, columns west to east (x ENU). The affine geotransform maps pixel corners to the CRS's
easting/northing [m]; for a CRS other than the local TM (e.g. UTM) it carries the grid convergence (a rotation of
about 0.59 deg at the default home) and the point scale factor, fitted on the grid corners through pyproj
(residual: micrometres). Pixels outside the measured support are NaN (the nodata value). Band descriptions give
z and the depth [m]; the tags hold the home point. QGIS and GDAL open the file in place.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from gprsar.geodesy import GeoReference
from gprsar.image import Image3D

logger = logging.getLogger(__name__)


def _step(a: np.ndarray, name: str) -> float:
    """The uniform spacing of an axis [m]; ValueError if the axis is not regular."""
    d = np.diff(np.asarray(a, dtype=np.float64))
    if d.size == 0:
        return 1.0
    if not np.allclose(d, d[0], rtol=1e-6, atol=1e-9) or d[0] <= 0:
        raise ValueError(f"image axis {name} is not regular and increasing")
    return float(d[0])


def depth_slice_transform(img: Image3D, ref: GeoReference) -> "rasterio.Affine":  # noqa: F821
    """The rasterio Affine (pixel col, row -> easting, northing [m]) of the image's x-y grid, north up."""
    from rasterio.transform import Affine

    dx, dy = _step(img.x, "x"), _step(img.y, "y")
    a, resid = ref.horizontal_affine(img.x, img.y)
    if resid > 1e-3:
        logger.warning("the ENU -> %s affine is off by %.3g m over the image", ref.crs, resid)
    x_left, y_top = float(img.x[0]) - 0.5 * dx, float(img.y[-1]) + 0.5 * dy
    c = a[0, 0] * x_left + a[0, 1] * y_top + a[0, 2]
    f = a[1, 0] * x_left + a[1, 1] * y_top + a[1, 2]
    return Affine(a[0, 0] * dx, -a[0, 1] * dy, c, a[1, 0] * dx, -a[1, 1] * dy, f)


def write_depth_slices(path: str | Path, img: Image3D, ref: GeoReference) -> Path:
    """Write |image| [nx, ny, nz] as a float32 GeoTIFF with one band per depth slice z[k] [m] at `path`."""
    import rasterio
    from rasterio.crs import CRS

    mag = np.asarray(img.magnitude, dtype=np.float32)
    bands = np.transpose(mag[:, ::-1, :], (2, 1, 0)).copy()  # [nz, ny (north first), nx]
    if img.mask is not None:
        bands[:, ~np.asarray(img.mask, dtype=bool)[:, ::-1].T] = np.nan
    path = Path(path)
    profile = dict(driver="GTiff", width=bands.shape[2], height=bands.shape[1], count=bands.shape[0],
                   dtype="float32", crs=CRS.from_wkt(ref.pyproj_crs().to_wkt()),
                   transform=depth_slice_transform(img, ref), nodata=np.nan, compress="deflate")
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(bands)
        for k, z in enumerate(img.z):
            dst.set_band_description(k + 1, f"z {z:.4f} m (depth {-z:.4f} m)")
        dst.update_tags(home_lat_deg=f"{ref.home.lat_deg:.10f}", home_lon_deg=f"{ref.home.lon_deg:.10f}",
                        home_alt_m=f"{ref.home.alt_m:.4f}", crs=ref.crs, method=str(img.meta.get("method", "")),
                        z_m=",".join(f"{z:.4f}" for z in img.z), units="|image| (linear, arbitrary)")
    return path
