"""Fast checks of the boundary-element reference's cylinder mesh (gprsar/fdtd/bem_reference.py)."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from gprsar.fdtd.bem_reference import cylinder_mesh


@pytest.mark.parametrize("radius,length,h", [(0.04, 0.20, 0.01), (0.02, 0.05, 0.004), (0.1, 0.3, 0.05)])
def test_cylinder_mesh_is_closed_outward_and_measures_right(radius, length, h):
    V, T = cylinder_mesh(radius, length, h)
    P = V[:, T]
    cross = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0], axis=0)
    area = 0.5 * np.linalg.norm(cross, axis=0)
    assert np.all(area > 0)
    # every directed edge appears once and its reverse once: closed, consistently oriented 2-manifold
    edges = Counter()
    for a, b, c in T.T:
        for e in ((a, b), (b, c), (c, a)):
            edges[e] += 1
    assert all(n == 1 for n in edges.values())
    assert all((b, a) in edges for a, b in edges)
    # outward: the divergence theorem gives +volume; areas converge to the exact ones (inscribed polygons)
    nth = max(12, math.ceil(2 * math.pi * radius / h))
    poly = 0.5 * nth * math.sin(2 * math.pi / nth)  # polygon area / r^2
    vol = np.sum(P.mean(axis=1) * cross) / 6
    assert vol == pytest.approx(poly * radius**2 * length, rel=1e-9)
    assert area.sum() == pytest.approx(2 * poly * radius**2 + nth * 2 * math.sin(math.pi / nth) * radius * length,
                                       rel=1e-9)
    assert np.max(np.linalg.norm(P[:, 1] - P[:, 0], axis=0)) <= 2.0 * h


def test_cylinder_mesh_rejects_bad_sizes():
    with pytest.raises(ValueError, match="must be > 0"):
        cylinder_mesh(0.0, 0.2, 0.01)
