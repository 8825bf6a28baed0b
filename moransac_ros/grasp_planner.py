"""
The `grasp_planner` node (`ros2 run moransac_ros grasp_planner`), a placeholder until the
ROS issue.
"""

import sys

from moransac_ros._placeholder import not_implemented


def main(argv: list[str] | None = None) -> int:
    """Entry point of `ros2 run moransac_ros grasp_planner`."""
    del argv
    return not_implemented('grasp_planner')


if __name__ == '__main__':
    sys.exit(main())
