"""A detected object: one 3D cluster of CFAR hits in the image (local ENU, metres)."""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class Detection:
    """Intensity-weighted centroid (x, y, z) [m], bounding-box extents [m], score and voxel count of a cluster."""

    x: float  # [m] across-track ENU
    y: float  # [m] along-track ENU
    z: float  # [m] ENU height (negative below the surface)
    extent_x: float  # [m] bounding box size along x (voxel count times the grid step)
    extent_y: float  # [m]
    extent_z: float  # [m]
    score: float  # peak |image| in the cluster over the image's peak |image| (0, 1], or peak CFAR ratio
    n_voxels: int

    def to_dict(self) -> dict:
        """Plain dict (JSON-ready)."""
        d = asdict(self)
        return {k: (int(v) if k == "n_voxels" else float(v)) for k, v in d.items()}


@dataclass(frozen=True)
class DetectionConfig:
    """CA-CFAR operating point and cluster size: the one source of these defaults (scenario [scoring], CLI)."""

    cfar_pfa: float = 1.0e-4  # design probability of false alarm per cell [-]
    cfar_guard: int = 2  # guard cells on each side [cells]
    cfar_train: int = 8  # training cells on each side [cells]
    cfar_min_voxels: int = 4  # smallest 3D cluster of CFAR hits kept as a detection [voxels]

    def __post_init__(self) -> None:
        if not 0.0 < self.cfar_pfa < 1.0:
            raise ValueError(f"cfar_pfa must be in (0, 1), got {self.cfar_pfa}")
        if self.cfar_guard < 0 or self.cfar_train < 1 or self.cfar_min_voxels < 1:
            raise ValueError(f"cfar_guard >= 0, cfar_train >= 1 and cfar_min_voxels >= 1 needed, got "
                             f"{self.cfar_guard}, {self.cfar_train}, {self.cfar_min_voxels}")
