"""Detections as a GeoJSON FeatureCollection (RFC 7946): Point [lon deg, lat deg, ellipsoidal height m] on WGS-84.

RFC 7946 allows no `crs` member: coordinates are always WGS-84 longitude, latitude (decimal degrees) and an
optional height above the ellipsoid. They are written with 9 decimals (0.1 mm), not the 6 (11 cm) the RFC
suggests, so a 5 cm image cell keeps its place. Each feature's properties hold the score, the depth below the
nominal surface, the local ENU position and the easting/northing in the run's projected CRS.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gprsar.geodesy import GeoReference, enu_to_wgs84

COORD_DECIMALS = 9  # degrees: 1e-9 deg = 0.1 mm


def detections_feature_collection(dets: Sequence[Mapping[str, Any]], ref: GeoReference) -> dict[str, Any]:
    """The GeoJSON FeatureCollection dict of detections (x, y, z m ENU, score, ...) placed by `ref`."""
    xyz = np.array([[d["x"], d["y"], d["z"]] for d in dets], dtype=np.float64).reshape(-1, 3)
    lla = enu_to_wgs84(xyz, ref.home)
    en = ref.enu_to_crs(xyz)
    features = []
    for k, d in enumerate(dets):
        props = {"id": k, "score": float(d["score"]), "depth_m": float(-d["z"]),
                 "x_enu_m": float(d["x"]), "y_enu_m": float(d["y"]), "z_enu_m": float(d["z"]),
                 "easting_m": round(float(en[k, 0]), 4), "northing_m": round(float(en[k, 1]), 4), "crs": ref.crs}
        for key in ("extent_x", "extent_y", "extent_z"):
            if key in d:
                props[f"{key}_m"] = float(d[key])
        if "n_voxels" in d:
            props["n_voxels"] = int(d["n_voxels"])
        coords = [round(float(lla[k, 1]), COORD_DECIMALS), round(float(lla[k, 0]), COORD_DECIMALS),
                  round(float(lla[k, 2]), 4)]
        features.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": coords},
                         "properties": props})
    fc: dict[str, Any] = {"type": "FeatureCollection", "features": features}
    if features:
        lon = [f["geometry"]["coordinates"][0] for f in features]
        lat = [f["geometry"]["coordinates"][1] for f in features]
        fc["bbox"] = [min(lon), min(lat), max(lon), max(lat)]
    return fc


def write_geojson(path: str | Path, dets: Sequence[Mapping[str, Any]], ref: GeoReference) -> Path:
    """Write detections as an RFC 7946 GeoJSON file (media type application/geo+json) at `path`."""
    path = Path(path)
    path.write_text(json.dumps(detections_feature_collection(dets, ref), indent=1, allow_nan=False) + "\n",
                    encoding="utf-8")
    return path
