"""
Geometry of RGB-D frames and point clouds.

Clouds from RGB-D images, normals, sampling, planes, per-cluster geometry, label
back-projection and rigid transforms.
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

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
"""Where each name lives: the package loads a module only when one of its names is used, so
that importing one light module of the package (e.g. from the robot's worker) stays light."""


def __getattr__(name: str) -> object:
    """Import the module that defines ``name`` on first use (PEP 562)."""
    if name in _HOMES:
        return getattr(importlib.import_module(_HOMES[name]), name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
