"""
Geometry of RGB-D frames and point clouds.

Clouds from RGB-D images, normals, sampling, planes, per-cluster geometry, label
back-projection and rigid transforms.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from moransac_core.lazy import lazy_exports

if TYPE_CHECKING:
    from moransac_core.geometry.cloud import (
        Cloud,
        estimate_normals,
        labels_to_image,
        rgbd_to_cloud,
        sample_cloud,
    )
    from moransac_core.geometry.clusters import (
        ClusterSet,
        summarize_clusters,
    )
    from moransac_core.geometry.planes import (
        fit_plane_svd,
        point_plane_distance,
    )

__all__ = [
    'Cloud',
    'ClusterSet',
    'estimate_normals',
    'fit_plane_svd',
    'labels_to_image',
    'point_plane_distance',
    'rgbd_to_cloud',
    'sample_cloud',
    'summarize_clusters',
]

_HOMES = {
    'Cloud': 'moransac_core.geometry.cloud',
    'estimate_normals': 'moransac_core.geometry.cloud',
    'labels_to_image': 'moransac_core.geometry.cloud',
    'rgbd_to_cloud': 'moransac_core.geometry.cloud',
    'sample_cloud': 'moransac_core.geometry.cloud',
    'ClusterSet': 'moransac_core.geometry.clusters',
    'summarize_clusters': 'moransac_core.geometry.clusters',
    'fit_plane_svd': 'moransac_core.geometry.planes',
    'point_plane_distance': 'moransac_core.geometry.planes',
}
"""Where each name lives (:func:`~moransac_core.lazy.lazy_exports` loads it on first use)."""


__getattr__ = lazy_exports(__name__, _HOMES)
