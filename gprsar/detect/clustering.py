"""Group CFAR hits into objects: 3D connected components with intensity-weighted centroids."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from gprsar.image import Image3D
from gprsar.detect.detection import Detection


def _step(axis: np.ndarray) -> float:
    return float(np.median(np.abs(np.diff(axis)))) if axis.size > 1 else 0.0


def cluster_detections(hits: np.ndarray, image: Image3D, connectivity: int = 3,
                       min_voxels: int = 1, ratio: np.ndarray | None = None) -> list[Detection]:
    """Detections from the connected components of hits bool [nx, ny, nz] (connectivity 1, 2 or 3 = 6/18/26).

    Position: |image|^2-weighted centroid [m]; extent: bounding-box size in voxels times the grid step [m];
    score: peak |image| of the cluster over the peak |image| of the whole image, or, when `ratio` (the CFAR
    statistic P / mean training power) is given, its peak in the cluster. Sorted by descending score.
    """
    hits = np.asarray(hits, dtype=bool)
    data = np.asarray(image.data)
    if hits.shape != data.shape:
        raise ValueError(f"hits shape {hits.shape} does not match the image {data.shape}")
    if connectivity not in (1, 2, 3):
        raise ValueError(f"connectivity must be 1, 2 or 3 (got {connectivity})")
    if ratio is not None and np.shape(ratio) != data.shape:
        raise ValueError(f"ratio shape {np.shape(ratio)} does not match the image {data.shape}")
    labels, n = ndimage.label(hits, structure=ndimage.generate_binary_structure(3, connectivity))
    if n == 0:
        return []
    mag = np.abs(data).astype(np.float64)
    power = mag**2
    peak_all = float(mag.max())
    ax, ay, az = (np.asarray(image.x, dtype=np.float64), np.asarray(image.y, dtype=np.float64),
                  np.asarray(image.z, dtype=np.float64))
    steps = (_step(ax), _step(ay), _step(az))
    out: list[Detection] = []
    for lab, sl in enumerate(ndimage.find_objects(labels), start=1):
        if sl is None:
            continue
        sel = labels[sl] == lab
        nvox = int(sel.sum())
        if nvox < min_voxels:
            continue
        idx = np.nonzero(sel)
        ii, jj, kk = (idx[0] + sl[0].start, idx[1] + sl[1].start, idx[2] + sl[2].start)
        w = power[ii, jj, kk]
        if not np.sum(w) > 0:
            w = np.ones_like(w)
        w = w / w.sum()
        if ratio is not None:
            score = float(np.max(np.asarray(ratio)[ii, jj, kk]))
        else:
            score = float(mag[ii, jj, kk].max() / peak_all) if peak_all > 0 else 0.0
        out.append(Detection(
            x=float(np.sum(w * ax[ii])), y=float(np.sum(w * ay[jj])), z=float(np.sum(w * az[kk])),
            extent_x=(sl[0].stop - sl[0].start) * steps[0], extent_y=(sl[1].stop - sl[1].start) * steps[1],
            extent_z=(sl[2].stop - sl[2].start) * steps[2], score=score, n_voxels=nvox))
    out.sort(key=lambda d: -d.score)
    return out
