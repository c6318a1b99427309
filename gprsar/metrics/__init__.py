"""Image-quality and detection metrics: PSCR, detection matching (Pd, false alarms), ROC, run scoring."""

from gprsar.metrics.matching import MatchResult, match_detections
from gprsar.metrics.pscr import pscr_db, pscr_details
from gprsar.metrics.roc import roc_curve
from gprsar.metrics.scoring import ScoringConfig, score, target_key

__all__ = ["MatchResult", "ScoringConfig", "match_detections", "pscr_db", "pscr_details", "roc_curve", "score",
           "target_key"]
