"""
The iterative multi-plane protocol the paper wraps around single-model estimators.

Section IV.A: "We implemented multi-plane clustering iteratively since they made a single model
hypothesis per execution. The methods continuously identify a plane hypothesis, extracting
inlier points, and then proceed with the same process for the remaining points." Here:

1. fit one plane to the points still in the pool (any :data:`PlaneFitter`);
2. split its inliers into connected components of the Euclidean radius graph (points closer
   than ``component_radius_m`` are linked), so coplanar but separate surfaces (two box tops
   at one height) become separate instances;
3. every component of at least ``min_plane_points`` points becomes a plane instance with its
   own least-squares (SVD) plane, and leaves the pool, unless that plane is tilted more than
   ``component_max_angle_deg`` from the fitted one: such a component is the strip where the
   threshold band of the fitted plane cuts through another surface (box tops at one height
   slice the side of a taller box), and taking it would split that surface in two;
4. repeat until fewer than ``min_plane_points`` points remain, ``max_planes`` planes exist, or
   ``max_consecutive_failures`` fits in a row gave no plane.

Small and tilted components: when a fit yields at least one accepted component, the others
go back to the pool (they are usually parts of other surfaces that the threshold band
crossed). When it yields none, all its inliers are dropped from the pool and stay
unassigned (label 0): otherwise the next fit would likely find the same fragmented plane
again. A fit with fewer than ``min_plane_points`` inliers in total is a failure that changes
nothing.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, cast

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from moransac_core.baselines.config import IterativeConfig
from moransac_core.geometry.cloud import Cloud
from moransac_core.geometry.planes import fit_plane_svd
from moransac_core.inference.segmenter import Segmentation

__all__ = [
    'IterativePlaneSegmenter',
    'PlaneFitter',
    'connected_components_radius',
    'empty_segmentation',
    'iterative_segment',
]

PlaneFitter = Callable[[np.ndarray, np.random.Generator], tuple[np.ndarray, np.ndarray]]
"""
``fit(index, rng) -> (plane, inlier_mask)``: fit one plane to the cloud points ``index`` (n,)
of the pool; return the plane (4,) and the (n,) boolean inlier mask over ``index``.
"""


def empty_segmentation(num_points: int) -> Segmentation:
    """Return the segmentation with no planes: all-zero labels and (0, 4) planes."""
    return Segmentation(np.zeros(num_points, np.int32), np.zeros((0, 4)))


def connected_components_radius(xyz: np.ndarray, radius_m: float) -> np.ndarray:
    """
    Label the connected components of (n, 3) points, linking every pair closer than radius_m.

    Returns (n,) int component ids, 0-based.
    """
    n = len(xyz)
    if n == 0:
        return np.zeros(0, np.int64)
    pairs = cKDTree(xyz).query_pairs(radius_m, output_type='ndarray')
    graph = coo_matrix(
        (np.ones(len(pairs), np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return cast(np.ndarray, labels)


def iterative_segment(
    xyz: np.ndarray,
    fit: PlaneFitter,
    config: IterativeConfig,
    rng: np.random.Generator,
) -> Segmentation:
    """
    Segment planes of (N, 3) points by repeated single-plane fits (the module's protocol).

    Returns labels (N,) int32 (0 = unassigned) and planes (M, 4), one least-squares plane per
    label, normals facing the camera.
    """
    xyz = np.asarray(xyz)
    n = len(xyz)
    labels = np.zeros(n, np.int32)
    planes: list[np.ndarray] = []
    pool = np.arange(n)
    failures = 0
    min_points = config.min_plane_points
    min_cos = float(np.cos(np.radians(config.component_max_angle_deg)))
    while (len(pool) >= min_points and len(planes) < config.max_planes
           and failures < config.max_consecutive_failures):
        plane, inlier_mask = fit(pool, rng)
        inliers = pool[inlier_mask]
        if len(inliers) < min_points:
            failures += 1
            continue
        component = connected_components_radius(xyz[inliers], config.component_radius_m)
        sizes = np.bincount(component)
        large = np.flatnonzero(sizes >= min_points)
        # Largest first, so the plane cap keeps the most important ones.
        large = large[np.argsort(-sizes[large], kind='stable')]
        accepted = []
        for c in large[:config.max_planes - len(planes)]:
            members = inliers[component == c]
            own = fit_plane_svd(xyz[members])
            if abs(float(own[:3] @ plane[:3])) >= min_cos:
                accepted.append((members, own))
        if not accepted:
            failures += 1
            pool = np.setdiff1d(pool, inliers, assume_unique=True)
            continue
        failures = 0
        taken = np.zeros(n, bool)
        for members, own in accepted:
            planes.append(own)
            labels[members] = len(planes)
            taken[members] = True
        pool = pool[~taken[pool]]
    if not planes:
        return empty_segmentation(n)
    return Segmentation(labels, np.stack(planes))


class IterativePlaneSegmenter:
    """
    Base of the segmenters that wrap one single-plane estimator in the iterative protocol.

    Subclasses set ``name``, keep a config with an ``iterative`` field in ``self.config``, and
    implement ``fit_plane(points, rng) -> (plane, inlier_mask)``.
    """

    name = ''
    config: Any
    seed: int

    def segment(self, cloud: Cloud) -> Segmentation:
        """Return plane instances of ``cloud``; deterministic for a fixed seed."""
        xyz = np.asarray(cloud.xyz, dtype=np.float64)
        if len(xyz) < 3:
            return empty_segmentation(len(xyz))
        rng = np.random.default_rng(self.seed)
        return iterative_segment(
            xyz, lambda index, r: self.fit_plane(xyz[index], r), self.config.iterative, rng)

    def fit_plane(
        self, points: np.ndarray, rng: np.random.Generator,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Fit one plane to (n, 3) points: the plane (4,) and the (n,) inlier mask."""
        raise NotImplementedError
