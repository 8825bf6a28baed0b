"""
ROS 2 (Jazzy) nodes around moransac_core: segmenter, grasp_planner and replay.

Each node module is thin: callbacks convert messages, call the core library, convert back.
"""

__all__: list[str] = []
