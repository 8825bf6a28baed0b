"""
Pure-Python core of moransac: geometry, I/O, synthetic scenes, metrics and plane segmenters.

Nothing here imports rclpy or any ROS message package; ``moransac_ros`` wraps this library.
"""

__all__: list[str] = []

__version__ = '0.1.0'
