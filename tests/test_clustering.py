"""3D clustering of CFAR hits: synthetic blobs give one detection each at their centres."""

import numpy as np
import pytest

from gprsar.image import Image3D
from gprsar.detect.clustering import cluster_detections


def blob_image():
    x = np.round(0.05 * np.arange(40), 6)
    y = np.round(0.05 * np.arange(50), 6)
    z = np.round(-0.01 * np.arange(20), 6)
    X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
    blobs = [((0.5, 1.0, -0.05), 2.0), ((1.5, 1.8, -0.12), 1.0)]
    data = np.zeros(X.shape, np.complex64)
    for (bx, by, bz), a in blobs:
        data += a * np.exp(-(((X - bx) / 0.06) ** 2 + ((Y - by) / 0.06) ** 2 + ((Z - bz) / 0.02) ** 2))
    return Image3D(x=x, y=y, z=z, data=data), blobs


def test_blobs_become_detections_at_their_centres():
    img, blobs = blob_image()
    hits = np.abs(img.data) > 0.3
    dets = cluster_detections(hits, img)
    assert len(dets) == 2
    assert dets[0].score == pytest.approx(1.0) and dets[1].score == pytest.approx(0.5, abs=0.02)
    for d, ((bx, by, bz), _) in zip(dets, blobs):
        assert abs(d.x - bx) < 0.01 and abs(d.y - by) < 0.01 and abs(d.z - bz) < 0.005
        assert d.n_voxels == int(np.sum(hits & (np.abs(img.x[:, None, None] - bx) < 0.3)))
        assert 0.05 <= d.extent_x <= 0.3 and 0.01 <= d.extent_z <= 0.1
    assert set(dets[0].to_dict()) == {"x", "y", "z", "extent_x", "extent_y", "extent_z", "score", "n_voxels"}


def test_connectivity_and_min_voxels():
    img, _ = blob_image()
    hits = np.zeros(img.data.shape, bool)
    hits[5, 5, 5] = hits[6, 6, 6] = True  # diagonal neighbours
    hits[20, 20, 10] = True
    assert len(cluster_detections(hits, img, connectivity=3)) == 2
    assert len(cluster_detections(hits, img, connectivity=1)) == 3
    assert len(cluster_detections(hits, img, connectivity=3, min_voxels=2)) == 1
    assert cluster_detections(np.zeros_like(hits), img) == []


def test_ratio_score_and_bad_shape():
    img, _ = blob_image()
    hits = np.abs(img.data) > 0.3
    ratio = np.abs(img.data) * 10.0
    dets = cluster_detections(hits, img, ratio=ratio)
    assert dets[0].score == pytest.approx(20.0, rel=1e-3)
    with pytest.raises(ValueError, match="hits shape"):
        cluster_detections(hits[:-1], img)
