"""Helpers shared by the tests: small analytic RGB-D frames with exact plane labels."""

from __future__ import annotations

import numpy as np

from moransac_core.io.frames import Frame


def analytic_frame(height: int = 120, width: int = 160) -> Frame:
    """
    A camera 0.8 m above a table (label 1) looking straight down, with two boxes.

    Box A's top (label 2) is 0.1 m above the table, box B's top (label 3) 0.15 m; pixels seen
    through the boxes' sides do not exist in this top-down view. Depth is exact.
    """
    K = np.array([[150.0, 0, width / 2], [0, 150.0, height / 2], [0, 0, 1]])
    depth = np.full((height, width), 0.8, np.float32)
    labels = np.ones((height, width), np.int32)
    objects = np.zeros((height, width), np.int32)
    depth[20:60, 20:70], labels[20:60, 20:70], objects[20:60, 20:70] = 0.7, 2, 1
    depth[60:100, 100:145], labels[60:100, 100:145], objects[60:100, 100:145] = 0.65, 3, 2
    depth[0:3, 0:3] = 0.0  # a few invalid pixels
    rng = np.random.default_rng(3)
    rgb = np.zeros((height, width, 3), np.uint8)
    palette = np.array([[0, 0, 0], [120, 110, 100], [200, 40, 40], [40, 60, 200]])
    rgb[:] = palette[labels]
    rgb = np.clip(rgb + rng.integers(-8, 9, rgb.shape), 0, 255).astype(np.uint8)
    return Frame(rgb=rgb, depth_m=depth, K=K, labels=labels, objects=objects, name='analytic')
