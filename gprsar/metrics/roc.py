"""ROC of the CFAR + clustering detector: Pd and false alarms per m^2 as the design Pfa sweeps."""

from __future__ import annotations

from typing import Sequence


from gprsar.image import Image3D
from gprsar.detect.cfar import cfar_alpha, cfar_statistic
from gprsar.detect.clustering import cluster_detections
from gprsar.metrics.matching import match_detections
from gprsar.scene import Target


def roc_curve(image: Image3D, targets: Sequence[Target], pfas: Sequence[float], guard: int, train: int,
              tolerance: float, area: tuple, **match_kwargs) -> list[dict]:
    """One dict per design Pfa (ascending): pfa, pd, false_alarms_per_m2, false_alarms, n_detections, duplicates."""
    pfas = sorted(float(p) for p in pfas)
    if not pfas:
        raise ValueError("pfas must hold at least one false-alarm probability")
    ratio, n_train = cfar_statistic(image, guard, train)  # the statistic is computed once; only alpha moves
    out = []
    for pfa in pfas:
        hits = ratio > cfar_alpha(pfa, n_train)
        dets = cluster_detections(hits, image)
        m = match_detections(dets, targets, tolerance, area, **match_kwargs)
        out.append({"pfa": pfa, "pd": m.pd, "false_alarms_per_m2": m.false_alarms_per_m2,
                    "false_alarms": m.false_alarms, "n_detections": m.n_detections, "duplicates": m.duplicates})
    return out
