"""Shared exit path of the node executables until the ROS nodes land (issue 4)."""

import sys


def not_implemented(node: str) -> int:
    """Tell the user the node is not available yet and return the exit status 2."""
    print(f'moransac_ros {node}: not implemented yet (the ROS 2 nodes arrive with the ROS issue); '
          'use the `moransac` command meanwhile', file=sys.stderr)
    return 2
