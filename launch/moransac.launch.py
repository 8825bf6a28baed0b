"""
Launch the segmenter and grasp_planner, optionally replay a bag into them and open RViz.

    ros2 launch moransac_ros moransac.launch.py
    ros2 launch moransac_ros moransac.launch.py bag:=/path/to/bag params_file:=my.yaml rviz:=true

Each node reads its own ``config/<node>.yaml`` (the grasp planner also ``config/robot.yaml``,
the robot cell), then ``params_file`` (one YAML keyed by node name, e.g.
``segmenter: {ros__parameters: {method: o3d-patches}}``) when given.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = 'moransac_ros'
CONFIG_FILES = {'grasp_planner': ['grasp_planner.yaml', 'robot.yaml']}


def _nodes(context: LaunchContext) -> list[Node]:
    share = get_package_share_directory(PACKAGE)
    params_file = LaunchConfiguration('params_file').perform(context)
    bag = LaunchConfiguration('bag').perform(context)

    def parameters(node: str, extra: dict | None = None) -> list:
        files = [os.path.join(share, 'config', name) for name in CONFIG_FILES.get(
            node, [f'{node}.yaml'])]
        return files + ([params_file] if params_file else []) + ([extra] if extra else [])

    nodes = [
        Node(package=PACKAGE, executable='segmenter', name='segmenter',
             parameters=parameters('segmenter'), output='screen'),
        Node(package=PACKAGE, executable='grasp_planner', name='grasp_planner',
             parameters=parameters('grasp_planner'), output='screen'),
    ]
    if bag:
        nodes.append(Node(package=PACKAGE, executable='replay', name='replay',
                          parameters=parameters('replay', {'bag': bag}), output='screen'))
    return nodes


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory(PACKAGE)
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value='',
                              description="YAML with the nodes' parameters, keyed by node name"),
        DeclareLaunchArgument('bag', default_value='',
                              description='rosbag2 folder to replay; empty for a live camera'),
        DeclareLaunchArgument('rviz', default_value='false',
                              description='Open RViz with clusters, planes and grasp pose'),
        OpaqueFunction(function=_nodes),
        Node(package='rviz2', executable='rviz2', name='rviz2', output='screen',
             arguments=['-d', os.path.join(share, 'launch', 'moransac.rviz')],
             condition=IfCondition(LaunchConfiguration('rviz'))),
    ])
