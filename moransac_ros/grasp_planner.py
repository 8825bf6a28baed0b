"""
The ``grasp_planner`` node (``ros2 run moransac_ros grasp_planner``): plane clusters in, a
suction pose out.

Subscribes to ``/moransac/clusters`` and publishes, for every cloud with a target,
``/moransac/grasp_pose`` (PoseStamped in the cloud's frame and stamp; z axis = approach
direction, into the surface) and ``/moransac/grasp_marker`` (an arrow along the approach).
The rule is :func:`moransac_core.grasp.select_grasp`.
"""

from __future__ import annotations

import sys

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from visualization_msgs.msg import Marker

from moransac_core.grasp import GraspConfig, select_grasp
from moransac_ros.conversions import ConversionError, pointcloud2_to_array
from moransac_ros.markers import grasp_marker, pose_msg
from moransac_ros.params import (
    ParamSpec,
    dataclass_from_params,
    declare_parameters,
    specs_from_dataclass,
)
from moransac_ros.qos import output_qos
from moransac_ros.runner import run_node
from moransac_ros.segmenter import CLUSTERS_TOPIC

POSE_TOPIC = '/moransac/grasp_pose'
MARKER_TOPIC = '/moransac/grasp_marker'
LOG_PERIOD_S = 5.0


def grasp_planner_specs() -> list[ParamSpec]:
    """Every parameter of the node; ``config/grasp_planner.yaml`` mirrors the defaults."""
    return specs_from_dataclass('target', GraspConfig,
                                {'min_cluster_points': (3, 10_000_000),
                                 'max_tilt_deg': (0.0, 90.0), 'min_height_m': (0.0, 10.0)},
                                read_only=True)


class GraspPlannerNode(Node):
    """The paper's suction target of every cluster cloud; see the module docstring."""

    def __init__(self) -> None:
        super().__init__('grasp_planner')
        values = declare_parameters(self, grasp_planner_specs())
        self._config = dataclass_from_params('target', GraspConfig, values)
        self._pose = self.create_publisher(PoseStamped, POSE_TOPIC, output_qos())
        self._marker = self.create_publisher(Marker, MARKER_TOPIC, output_qos())
        self.create_subscription(PointCloud2, CLUSTERS_TOPIC, self._on_clusters,
                                 output_qos(depth=1))

    def _on_clusters(self, msg: PointCloud2) -> None:
        try:
            points = pointcloud2_to_array(msg).reshape(-1)
            xyz = np.stack([points['x'], points['y'], points['z']], axis=1)
            labels = points['label']
        except (ConversionError, ValueError) as exc:  # a missing field: ValueError
            self.get_logger().warning(f'skipping cloud: {exc}',
                                      throttle_duration_sec=LOG_PERIOD_S)
            return
        target = select_grasp(xyz, labels, self._config).best
        if target is None:
            self.get_logger().info('no suction target in this cloud',
                                   throttle_duration_sec=LOG_PERIOD_S)
            return
        self._pose.publish(PoseStamped(header=msg.header,
                                       pose=pose_msg(target.point, target.rotation)))
        self._marker.publish(grasp_marker(target, msg.header))


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run moransac_ros grasp_planner``."""
    return run_node('grasp_planner', GraspPlannerNode, argv=argv)


if __name__ == '__main__':
    sys.exit(main())
