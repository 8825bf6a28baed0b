"""Helpers shared by the tests: small analytic RGB-D frames with exact plane labels, and the UR
emulator as a fixture body."""

from __future__ import annotations

import contextlib
import io
import time
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

from moransac_core.io.frames import Frame


def run_cli(*args: str) -> tuple[int, str, str]:
    """(exit status, stderr, stdout) of ``moransac ARGS`` in this process; argparse errors
    give status 2."""
    from moransac_core.cli import main

    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            status = main(list(args))
        except SystemExit as exc:
            status = exc.code
    return status, err.getvalue(), out.getvalue()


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


@contextmanager
def running_emulator(time_scale: float, contact_z_m: float = 0.05) -> Iterator[object]:
    """
    A UR emulator process on the real UR ports for the duration of the block, with the
    vacuum sealing at or below ``contact_z_m``; the test is skipped without ur_rtde, when
    another emulator holds the port lock for a minute, or when a UR port is taken.
    """
    import importlib.util

    import pytest

    from moransac_core.testing.ur_emulator import EmulatorConfig, EmulatorPortError, VacuumModel
    from moransac_core.testing.ur_emulator.process import EmulatorProcess, port_lock

    if importlib.util.find_spec('rtde_control') is None:  # find, never import, ur_rtde here
        pytest.skip('ur_rtde is not installed')
    with port_lock(60.0) as locked:
        if not locked:
            pytest.skip('another UR emulator held the port lock for 60 s')
        config = EmulatorConfig(time_scale=time_scale,
                                vacuum=VacuumModel(contact_z_m=contact_z_m))
        process = EmulatorProcess(config)
        try:
            process.start()
        except EmulatorPortError as error:
            pytest.skip(f'a UR port is taken: {error}')
        try:
            yield process
        finally:
            process.stop()


def feed_segmenter(node: object, stamp_s: int, color: object, depth: object,
                   info: object) -> None:
    """
    Hand one frame to an in-process SegmenterNode's callbacks (as its subscriptions would),
    stamped ``stamp_s``, and wait until its worker has finished with it.
    """
    counts = node._counts  # type: ignore[attr-defined]
    done = counts['malformed'] + counts['segmented']
    for msg in (color, depth, info):
        msg.header.stamp.sec = stamp_s  # type: ignore[attr-defined]
    node._on_info(info)  # type: ignore[attr-defined]
    node._on_color(color)  # type: ignore[attr-defined]
    node._on_depth(depth)  # type: ignore[attr-defined]
    deadline = time.monotonic() + 30
    while counts['malformed'] + counts['segmented'] == done:
        assert time.monotonic() < deadline, f'frame {stamp_s} never processed'
        assert node._worker.is_alive(), 'the worker thread died'  # type: ignore[attr-defined]
        time.sleep(0.01)


@contextmanager
def in_process_segmenter(domain_id: int, *args: str) -> Iterator[object]:
    """
    A SegmenterNode in this process (ransac, 4000 points, then ``args`` as ``-p`` values) on
    ``domain_id``; closed, destroyed and rclpy shut down afterwards.
    """
    import rclpy

    from moransac_ros.segmenter import SegmenterNode

    params = ['method:=ransac', 'pipeline.num_points:=4000', *args]
    rclpy.init(args=['segmenter', '--ros-args', *[a for p in params for a in ('-p', p)]],
               domain_id=domain_id)
    node = SegmenterNode()
    try:
        yield node
    finally:
        node.close()
        node.destroy_node()
        rclpy.try_shutdown()
