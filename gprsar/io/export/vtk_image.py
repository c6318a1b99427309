"""The image volume as VTK image data (.vti, pyevtk) for ParaView: local frame, x east, y north, z up [m].

VTK image data is axis-aligned, so the volume is written in the local frame of the run: ENU with z = 0 at the
nominal soil surface, which is also the local transverse Mercator at home (easting = x, northing = y to a few
micrometres). Point data: `magnitude` (|image|) and `support` (1 where measured); field data: the home point
(home_lat_deg, home_lon_deg, home_alt_m) and the grid convergence of the run's CRS [deg] to go to it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gprsar.geodesy import GeoReference
from gprsar.image import Image3D
from gprsar.io.export.geotiff import _step


def write_vti(path: str | Path, img: Image3D, ref: GeoReference) -> Path:
    """Write |image| [nx, ny, nz] as VTK ImageData (points at the voxel centres) at `path` (.vti)."""
    from pyevtk.hl import imageToVTK

    path = Path(path)
    if path.suffix != ".vti":
        raise ValueError(f"VTK image data files end in .vti, got {path.name}")
    mag = np.ascontiguousarray(img.magnitude, dtype=np.float32)
    support = np.ones(mag.shape, dtype=np.float32)
    if img.mask is not None:
        support *= np.asarray(img.mask, dtype=np.float32)[:, :, None]
    origin = (float(img.x[0]), float(img.y[0]), float(img.z[0]))
    spacing = (_step(img.x, "x"), _step(img.y, "y"), _step(img.z, "z"))
    field = {"home_lat_deg": np.array([ref.home.lat_deg]), "home_lon_deg": np.array([ref.home.lon_deg]),
             "home_alt_m": np.array([ref.home.alt_m]), "grid_convergence_deg": np.array([ref.grid_convergence_deg()])}
    out = Path(imageToVTK(str(path.with_suffix("")), origin=origin, spacing=spacing,
                          pointData={"magnitude": mag, "support": support}, fieldData=field))
    _hoist_field_data(out)
    return out


def _hoist_field_data(path: Path) -> None:
    """Move pyevtk's <FieldData> out of <Piece> to <ImageData>, where VTK's XML reader (ParaView) reads it.

    pyevtk 1.7 writes it inside <Piece> and without NumberOfTuples, and VTK then drops it; the appended-data
    offsets do not depend on the XML header, so moving the block leaves the data in place.
    """
    raw = path.read_bytes()
    cut = raw.find(b"<AppendedData")
    head, tail = raw[:cut], raw[cut:]
    a, b = head.find(b"<FieldData>"), head.find(b"</FieldData>")
    piece = head.find(b"<Piece")
    if a < 0 or b < 0 or piece < 0 or piece > a:
        return
    b += len(b"</FieldData>\n")
    block = head[a:b].replace(b"<DataArray ", b'<DataArray NumberOfTuples="1" ')  # one value each
    head = head[:a] + head[b:]
    path.write_bytes(head[:piece] + block + head[piece:] + tail)
