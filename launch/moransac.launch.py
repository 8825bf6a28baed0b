"""
Launch the segmenter and grasp_planner, and optionally replay a bag into them.

    ros2 launch moransac_ros moransac.launch.py bag:=/path/to/bag params_file:=my.yaml
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory('moransac_ros')
    params_file = LaunchConfiguration('params_file')
    bag = LaunchConfiguration('bag')
    return LaunchDescription([
        DeclareLaunchArgument('params_file',
                              default_value=os.path.join(share, 'config', 'segmenter.yaml'),
                              description="YAML with the nodes' parameters, keyed by node name"),
        DeclareLaunchArgument('bag', default_value='',
                              description='rosbag2 folder to replay; empty for a live camera'),
        Node(package='moransac_ros', executable='segmenter', name='segmenter',
             parameters=[params_file], output='screen'),
        Node(package='moransac_ros', executable='grasp_planner', name='grasp_planner',
             parameters=[params_file], output='screen'),
        Node(package='moransac_ros', executable='replay', name='replay',
             parameters=[params_file, {'bag': bag}], output='screen',
             condition=IfCondition(PythonExpression(["'", bag, "' != ''"]))),
    ])
