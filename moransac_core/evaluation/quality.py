"""Label-free measures of a segmentation, for real frames without ground truth."""

from __future__ import annotations

import numpy as np

from moransac_core.geometry.noise import DepthNoise
from moransac_core.inference.frame import FrameResult
from moransac_core.io.frames import Frame

__all__ = ['cluster_quality']


def cluster_quality(frame: Frame, result: FrameResult) -> dict[str, float]:
    """
    Coverage and planarity of a frame's clusters.

    ``coverage``: fraction of valid pixels with a label. ``median_rms_mm``: median over
    clusters of the RMS distance of their pixels' points to the cluster's plane.
    ``within_10mm``: fraction of labelled pixels closer than 10 mm to their cluster's plane
    (NaN without labelled pixels). ``within_noise``: the same with the band at least 3 σ(z)
    of the camera's noise model (:class:`~moransac_core.geometry.noise.DepthNoise`, 10 mm
    from 1.1 m on): a surface 2-4 m away is 10-40 mm noisy, so a whole floor fails the fixed
    band that its pieces, each with a plane of its own, pass.
    """
    _, points, labels = result.labelled_points(frame)
    xyz = np.asarray(points, dtype=np.float64)
    rms, near, near_noise, labelled = [], 0, 0, 0
    noise = DepthNoise()
    for label, plane in enumerate(result.planes, start=1):
        points = xyz[labels == label]
        if len(points):
            residual = np.abs(points @ plane[:3] + plane[3])
            rms.append(float(np.sqrt(np.mean(residual ** 2))))
            near += int(np.count_nonzero(residual < 0.01))
            band = np.maximum(0.01, 3.0 * noise.sigma_m(points[:, 2]))
            near_noise += int(np.count_nonzero(residual < band))
            labelled += len(points)
    return {
        'coverage': float(np.mean(labels > 0)) if len(labels) else 0.0,
        'median_rms_mm': float(np.median(rms) * 1e3) if rms else float('nan'),
        'within_10mm': near / labelled if labelled else float('nan'),
        'within_noise': near_noise / labelled if labelled else float('nan'),
    }
