"""Detections as KML Placemarks (OGC KML 2.2): Point lon,lat on WGS-84, clamped to the ground, score and depth.

The targets are buried, so the pins are clamped to the ground surface (altitudeMode clampToGround); the depth
below the nominal surface [m] and the score [-] are in each Placemark's ExtendedData and description.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gprsar.geodesy import GeoReference, enu_to_wgs84

KML_NS = "http://www.opengis.net/kml/2.2"


def write_kml(path: str | Path, dets: Sequence[Mapping[str, Any]], ref: GeoReference, *,
              name: str = "detections") -> Path:
    """Write detections (x, y, z m ENU, score) as a KML document of Placemarks at `path`."""
    ET.register_namespace("", KML_NS)
    root = ET.Element(f"{{{KML_NS}}}kml")
    doc = ET.SubElement(root, f"{{{KML_NS}}}Document")
    ET.SubElement(doc, f"{{{KML_NS}}}name").text = name
    xyz = np.array([[d["x"], d["y"], d["z"]] for d in dets], dtype=np.float64).reshape(-1, 3)
    lla = enu_to_wgs84(xyz, ref.home)
    for k, d in enumerate(dets):
        pm = ET.SubElement(doc, f"{{{KML_NS}}}Placemark")
        depth, score = float(-d["z"]), float(d["score"])
        ET.SubElement(pm, f"{{{KML_NS}}}name").text = f"D{k}"
        ET.SubElement(pm, f"{{{KML_NS}}}description").text = f"score {score:.3f}, depth {depth:.3f} m"
        ext = ET.SubElement(pm, f"{{{KML_NS}}}ExtendedData")
        for key, value in (("score", f"{score:.6g}"), ("depth_m", f"{depth:.4f}"), ("x_enu_m", f"{d['x']:.4f}"),
                           ("y_enu_m", f"{d['y']:.4f}"), ("z_enu_m", f"{d['z']:.4f}")):
            data = ET.SubElement(ext, f"{{{KML_NS}}}Data", name=key)
            ET.SubElement(data, f"{{{KML_NS}}}value").text = value
        pt = ET.SubElement(pm, f"{{{KML_NS}}}Point")
        ET.SubElement(pt, f"{{{KML_NS}}}altitudeMode").text = "clampToGround"
        ET.SubElement(pt, f"{{{KML_NS}}}coordinates").text = f"{lla[k, 1]:.9f},{lla[k, 0]:.9f},0"
    path = Path(path)
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
    return path
