"""
Suction grasp targets from plane clusters.

* :mod:`~moransac_core.grasp.clusters`: :class:`ClusterSet`, per-cluster centroid, plane,
  in-plane axes and extents of a labelled cloud, vectorised over clusters.
* :mod:`~moransac_core.grasp.target`: the paper's rule (the centroid of the cluster farthest
  from the supporting table plane) as :func:`pick_suction_target` with
  :class:`GraspTargetConfig`, returning a :class:`GraspTarget` pose in the camera frame.
"""

from moransac_core.grasp.clusters import ClusterSet, rotation_to_quaternion, summarize_clusters
from moransac_core.grasp.target import GraspTarget, GraspTargetConfig, pick_suction_target

__all__ = [
    'ClusterSet',
    'GraspTarget',
    'GraspTargetConfig',
    'pick_suction_target',
    'rotation_to_quaternion',
    'summarize_clusters',
]
