"""Score one processing run against the buried truth: PSCR per target and image, detection matching."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from gprsar.image import Image3D
from gprsar.metrics.matching import match_detections
from gprsar.metrics.pscr import pscr_db
from gprsar.scene import Target


@dataclass(frozen=True)
class ScoringConfig:
    """Scoring settings: the one source of these defaults (scenario [scoring], process CLI)."""

    match_tolerance: float = 0.15  # a detection this close [m] to a target's footprint matches it
    clutter_region: float = 1.0  # side [m] of the square clutter region centred on each target (PSCR)

    def __post_init__(self) -> None:
        if not (self.match_tolerance >= 0.0 and self.clutter_region > 0.0):
            raise ValueError(f"match_tolerance must be >= 0 and clutter_region > 0, got {self.match_tolerance}, "
                             f"{self.clutter_region}")


def target_key(t: Target) -> str:
    """The key a target's metrics are stored under: its id, else its label."""
    return t.id or t.label


def score(images: Mapping[str, Image3D], dets: Sequence, targets: Sequence[Target], primary: str,
          config: ScoringConfig = ScoringConfig()) -> dict[str, Any]:
    """PSCR [dB] per target (keyed by id) and image, and the detection matching of the primary image.

    A target whose clutter region holds no supported pixel (outside the image, or in a masked hole) gets PSCR
    None and a note, so one badly covered target never hides the others' scores.
    """
    img = images[primary]
    area = (float(img.x[0]), float(img.x[-1]), float(img.y[0]), float(img.y[-1]))
    m = match_detections(dets, targets, config.match_tolerance, area)
    notes: list[str] = []
    pscr: dict[str, dict[str, float | None]] = {}
    for name, im in images.items():
        pscr[name] = {}
        for t in targets:
            try:
                pscr[name][target_key(t)] = pscr_db(im, t, config.clutter_region)
            except ValueError as exc:
                pscr[name][target_key(t)] = None
                notes.append(f"{name} PSCR of {target_key(t)}: {exc}")
    md = m.to_dict()
    md["ids"] = [target_key(t) for t in targets]
    return {"pscr_db": pscr, "match": md, "pd": md["pd"], "false_alarms_per_m2": md["false_alarms_per_m2"],
            "localisation_error_m": dict(zip(md["ids"], md["position_error_m"])),
            "tolerance_m": config.match_tolerance, "clutter_region_m": config.clutter_region, "notes": notes}
