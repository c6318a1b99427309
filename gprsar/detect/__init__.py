"""Target detection on the 3D image: CA-CFAR per horizontal slice and 3D clustering of the hits."""

from gprsar.detect.cfar import cfar_alpha, cfar_detect, cfar_statistic
from gprsar.detect.cfar_detector import detect
from gprsar.detect.clustering import cluster_detections
from gprsar.detect.detection import Detection, DetectionConfig

__all__ = ["Detection", "DetectionConfig", "cfar_alpha", "cfar_detect", "cfar_statistic", "cluster_detections",
           "detect"]
