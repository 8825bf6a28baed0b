"""
Open3D planar patches (``PointCloud.detect_planar_patches``, Araújo and Oliveira 2020).

Open3D returns one oriented bounding box per patch: ``R[:, 2]`` is the patch normal, the
extents span the patch in its plane and the box is thin across it. It does not say which
points a patch holds, so they are recovered here:

1. Plane refinement. Open3D estimates a patch plane from the coordinate-wise medians of its
   points and normals; on a tilted, holed surface (a table around objects) that plane can sit
   centimetres off the points, outside its own box. So each patch plane is refitted by SVD to
   the points in its box inflated across the plane by ``refine_band_m`` (and in the plane by
   ``box_margin_m``) whose normals agree with the patch normal within
   ``normal_agreement_deg``, then refitted twice more to those within
   ``distance_threshold_m`` of the previous fit.
2. Assignment. Every point goes to the patch whose box (grown in the plane by
   ``box_margin_m``) holds it and whose refined plane is nearest, provided that distance is
   below ``distance_threshold_m``.

Patches left with fewer than ``min_plane_points`` points are dropped; each remaining one gets
the SVD plane of its points. The method uses no random numbers; ``seed`` is accepted for a
uniform interface.
"""

from __future__ import annotations

from typing import cast

import numpy as np

from moransac_core.baselines.config import O3dPatchesConfig
from moransac_core.baselines.iterative import empty_segmentation
from moransac_core.baselines.open3d_ransac import import_open3d
from moransac_core.geometry.cloud import Cloud
from moransac_core.geometry.planes import fit_plane_svd, orient_towards_origin
from moransac_core.geometry.ransac import plane_residuals
from moransac_core.inference.segmenter import Segmentation

__all__ = ['O3dPatchesSegmenter', 'assign_to_patches', 'box_coordinates', 'refine_patch_plane']

_MIN_POINTS_FOR_OPEN3D = 10
"""Open3D's patch detector needs a few neighbourhoods to work with."""


def box_coordinates(xyz: np.ndarray, centre: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Coordinates (N, 3) of points in a box frame: in-plane x, y and z along the normal."""
    return cast(np.ndarray, (xyz - centre) @ rotation)


def refine_patch_plane(
    xyz: np.ndarray,
    normals: np.ndarray,
    centre: np.ndarray,
    rotation: np.ndarray,
    extent: np.ndarray,
    config: O3dPatchesConfig,
) -> np.ndarray:
    """Refit one patch plane to the points its inflated box holds (step 1 of the module)."""
    local = box_coordinates(xyz, centre, rotation)
    normal = rotation[:, 2]
    cos_min = float(np.cos(np.radians(config.normal_agreement_deg)))
    held = ((np.abs(local[:, :2]) <= extent[:2] / 2 + config.box_margin_m).all(axis=1)
            & (np.abs(local[:, 2]) <= extent[2] / 2 + config.refine_band_m)
            & (np.abs(normals @ normal) >= cos_min))
    plane = orient_towards_origin(np.append(normal, -normal @ centre))
    points = xyz[held]
    for _ in range(3):
        if len(points) < 3:
            break
        plane = fit_plane_svd(points)
        points = points[plane_residuals(points, plane)[0] < config.distance_threshold_m]
    return plane


def assign_to_patches(
    xyz: np.ndarray,
    planes: np.ndarray,
    centres: np.ndarray,
    rotations: np.ndarray,
    extents: np.ndarray,
    distance_threshold_m: float,
    box_margin_m: float,
) -> np.ndarray:
    """
    Patch of every point: (N,) int, 0-based patch index, -1 for none (step 2 of the module).

    ``planes`` (M, 4) are the refined patch planes; ``centres`` (M, 3), ``rotations``
    (M, 3, 3) and ``extents`` (M, 3) describe Open3D's boxes.
    """
    n = len(xyz)
    best = np.full(n, -1, np.int64)
    nearest = np.full(n, np.inf)
    for m in range(len(planes)):
        local = (xyz - centres[m]) @ rotations[m][:, :2]  # (N, 2) in the patch plane
        inside = (np.abs(local) <= extents[m, :2] / 2.0 + box_margin_m).all(axis=1)
        distance = plane_residuals(xyz, planes[m])[0]
        better = inside & (distance < distance_threshold_m) & (distance < nearest)
        best[better], nearest[better] = m, distance[better]
    return best


class O3dPatchesSegmenter:
    """Open3D planar-patch detection; deterministic (no randomness)."""

    name = 'o3d-patches'

    def __init__(self, config: O3dPatchesConfig | None = None, seed: int = 0) -> None:
        self.config = config if config is not None else O3dPatchesConfig()
        self.seed = seed

    def segment(self, cloud: Cloud) -> Segmentation:
        """Return plane instances of ``cloud``."""
        o3d = import_open3d()
        cfg = self.config
        xyz = np.asarray(cloud.xyz, dtype=np.float64)
        n = len(xyz)
        if n < max(_MIN_POINTS_FOR_OPEN3D, cfg.min_plane_points):
            return empty_segmentation(n)
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
        pcd.normals = o3d.utility.Vector3dVector(np.asarray(cloud.normals, dtype=np.float64))
        boxes = pcd.detect_planar_patches(
            normal_variance_threshold_deg=cfg.normal_variance_threshold_deg,
            coplanarity_deg=cfg.coplanarity_deg,
            outlier_ratio=cfg.outlier_ratio,
            min_plane_edge_length=cfg.min_plane_edge_length_m,
            min_num_points=cfg.min_num_points,
            search_param=o3d.geometry.KDTreeSearchParamKNN(knn=cfg.search_knn))
        if not boxes:
            return empty_segmentation(n)
        centres = np.array([np.asarray(b.center) for b in boxes])
        rotations = np.array([np.asarray(b.R) for b in boxes])
        extents = np.array([np.asarray(b.extent) for b in boxes])
        normals = np.asarray(cloud.normals, dtype=np.float64)
        planes = np.array([refine_patch_plane(xyz, normals, c, r, e, cfg)
                           for c, r, e in zip(centres, rotations, extents, strict=True)])
        patch = assign_to_patches(xyz, planes, centres, rotations, extents,
                                  cfg.distance_threshold_m, cfg.box_margin_m)
        labels = np.zeros(n, np.int32)
        kept = []
        for p in range(len(boxes)):
            members = np.flatnonzero(patch == p)
            if len(members) < cfg.min_plane_points:
                continue
            kept.append(fit_plane_svd(xyz[members]))
            labels[members] = len(kept)
        if not kept:
            return empty_segmentation(n)
        return Segmentation(labels, np.stack(kept))
