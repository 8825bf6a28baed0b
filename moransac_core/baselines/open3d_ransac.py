"""
Iterative Open3D RANSAC: ``PointCloud.segment_plane`` inside the iterative protocol.

Each fit runs Open3D on a random subset of at most ``fit_points`` pool points and takes as
inliers all pool points within ``distance_threshold_m`` of the plane it returns.

Open3D draws its samples from one process-wide generator. To keep ``segment`` deterministic
without touching any other global state, every fit reseeds that generator
(``open3d.utility.random.seed``) with a value drawn from the segmenter's own
``numpy.random.Generator``. Open3D 0.20's RANSAC is then reproducible run to run (tested),
provided ``probability`` is 1: its early exit depends on thread timing.
"""

from __future__ import annotations

from types import ModuleType

import numpy as np

from moransac_core.baselines.config import RansacConfig
from moransac_core.baselines.iterative import empty_segmentation, iterative_segment
from moransac_core.baselines.search import scoring_subset
from moransac_core.errors import MethodUnavailableError
from moransac_core.geometry.cloud import Cloud
from moransac_core.geometry.planes import orient_towards_origin
from moransac_core.geometry.ransac import plane_residuals
from moransac_core.inference.segmenter import Segmentation

__all__ = ['Open3dRansacSegmenter', 'import_open3d']


def import_open3d() -> ModuleType:
    """Import Open3D or raise :class:`MethodUnavailableError` saying how to get it."""
    try:
        import open3d
    except ImportError as exc:
        raise MethodUnavailableError(
            'this method needs open3d (pip install open3d)') from exc
    return open3d


class Open3dRansacSegmenter:
    """Iterative multi-plane RANSAC with Open3D; deterministic for a fixed seed."""

    name = 'ransac'

    def __init__(self, config: RansacConfig | None = None, seed: int = 0) -> None:
        self.config = config if config is not None else RansacConfig()
        self.seed = seed

    def segment(self, cloud: Cloud) -> Segmentation:
        """Return plane instances of ``cloud``."""
        o3d = import_open3d()
        cfg = self.config
        xyz = np.asarray(cloud.xyz, dtype=np.float64)
        if len(xyz) < max(3, cfg.ransac_n):
            return empty_segmentation(len(xyz))
        rng = np.random.default_rng(self.seed)

        def fit(index: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
            points = xyz[index]
            subset = points[scoring_subset(len(points), cfg.fit_points, rng)]
            pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(subset))
            o3d.utility.random.seed(int(rng.integers(0, 2 ** 31 - 1)))
            plane, _ = pcd.segment_plane(
                distance_threshold=cfg.distance_threshold_m, ransac_n=cfg.ransac_n,
                num_iterations=cfg.num_iterations, probability=cfg.probability)
            plane = orient_towards_origin(np.asarray(plane, dtype=np.float64))
            return plane, plane_residuals(points, plane)[0] < cfg.distance_threshold_m

        return iterative_segment(xyz, fit, cfg.iterative, rng)
