"""Detections of one image at one operating point: CA-CFAR hits clustered into objects."""

from __future__ import annotations

from gprsar.detect.cfar import cfar_detect
from gprsar.detect.clustering import cluster_detections
from gprsar.detect.detection import Detection, DetectionConfig
from gprsar.image import Image3D


def detect(image: Image3D, config: DetectionConfig = DetectionConfig()) -> list[Detection]:
    """CA-CFAR on each slice of |image|^2, hits clustered in 3D; clusters >= cfar_min_voxels, by score."""
    hits = cfar_detect(image, config.cfar_pfa, config.cfar_guard, config.cfar_train)
    return cluster_detections(hits, image, min_voxels=config.cfar_min_voxels)
