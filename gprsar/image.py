"""The 3D GPR-SAR image on a regular local-ENU grid: the type the chain produces and detection and metrics read."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class Image3D:
    """Complex (or real) reflectivity on axes x [nx], y [ny], z [nz] in metres (z <= 0 below the surface)."""

    x: np.ndarray  # [nx] across-track ENU [m]
    y: np.ndarray  # [ny] along-track ENU [m]
    z: np.ndarray  # [nz] ENU height [m], 0 = nominal soil surface, negative below
    data: np.ndarray  # [nx, ny, nz] complex64 or float32
    mask: np.ndarray | None = None  # bool [nx, ny]: True where the image is supported by measurements
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def magnitude(self) -> np.ndarray:
        """|reflectivity| [nx, ny, nz] as float32."""
        return np.abs(self.data).astype(np.float32)

    def slice_index(self, z: float) -> int:
        """Index of the horizontal slice nearest to height z [m]."""
        return int(np.argmin(np.abs(self.z - z)))
