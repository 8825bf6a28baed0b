"""
Geometry of RGB-D frames and point clouds.

Clouds from RGB-D images, normals, sampling, planes, per-cluster geometry, label
back-projection and rigid transforms.
"""

from moransac_core.geometry.cloud import (
    Cloud,
    estimate_normals,
    labels_to_image,
    rgbd_to_cloud,
    sample_cloud,
)
from moransac_core.geometry.clusters import ClusterSet, summarize_clusters
from moransac_core.geometry.planes import fit_plane_svd, point_plane_distance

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
