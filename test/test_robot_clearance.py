"""
The tool's swept volume against the captured cloud (moransac_core.robot.clearance): a
neighbour in a move's path refuses the pick before any command; the table, the target's own
points, lower neighbours and a few flying pixels do not.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from moransac_core.geometry.transforms import (
    invert_transform,
    pose_to_matrix,
    rotvec_to_matrix,
    transform_points,
)
from moransac_core.grasp.candidates import GraspCandidates
from moransac_core.grasp.select import GraspSelection
from moransac_core.robot import PickController, RobotSetup, SafetyError, SimRobot, plan_pick
from moransac_core.robot.clearance import (
    MIN_OBSTACLE_POINTS,
    SceneCloud,
    check_clearance,
    obstacles_above_target,
    tool_boxes,
)
from moransac_core.robot.clearing import ClearConfig, TableClearer
from moransac_core.robot.safety import interpolate_pose

SETUP = replace(RobotSetup(), driver=replace(RobotSetup().driver, dry_run=False))
SAFETY = SETUP.safety
OBSERVE = np.array(SETUP.pick.observe_pose)
T_BASE_CAM = pose_to_matrix(OBSERVE) @ SETUP.hand_eye.T_tcp_cam
DOWN_CAM = np.array([0.0, 0.0, 1.0])  # the camera looks straight down at the observe pose
TARGET = np.array([0.45, 0.0, 0.05])  # the top of a 5 cm box


def _slab(centre: object, half: object, step: float = 0.004) -> np.ndarray:
    """(N, 3) base-frame points filling the top face of a box: its surface as a camera sees."""
    c, h = np.asarray(centre, float), np.asarray(half, float)
    xs = np.arange(c[0] - h[0], c[0] + h[0] + 1e-9, step)
    ys = np.arange(c[1] - h[1], c[1] + h[1] + 1e-9, step)
    grid = np.stack(np.meshgrid(xs, ys, indexing='ij'), -1).reshape(-1, 2)
    return np.column_stack([grid, np.full(len(grid), c[2])])


def _scene(*parts: tuple[np.ndarray, int]) -> SceneCloud:
    """A scene of (base points, label) parts, as the camera at the observe pose sees it."""
    points = np.concatenate([p for p, _ in parts])
    labels = np.concatenate([np.full(len(p), label) for p, label in parts])
    return SceneCloud(transform_points(invert_transform(T_BASE_CAM), points), labels, 2)


TABLE = (_slab((0.45, 0.0, 0.0), (0.15, 0.2), 0.01), 1)
TOP = (_slab(TARGET, (0.03, 0.03)), 2)


def _plan(scene: SceneCloud | None, target: object = TARGET):
    cam = transform_points(invert_transform(T_BASE_CAM), np.asarray(target, float))
    return plan_pick(cam, DOWN_CAM, OBSERVE, SETUP, scene)


def test_a_clear_scene_passes_and_the_target_table_and_lower_objects_do_not_count() -> None:
    lower = (_slab((0.45, 0.06, 0.03), (0.02, 0.02)), 3)  # beside, 2 cm lower than the target
    plan = _plan(_scene(TABLE, TOP, lower))
    assert [w.name for w in plan.waypoints][:3] == ['pre_grasp', 'contact', 'lift']
    # None of those points is an obstacle at all.
    obstacles = obstacles_above_target(_scene(TABLE, TOP, lower), T_BASE_CAM, plan.target_base,
                                       plan.approach_base, SAFETY)
    assert len(obstacles) == 0


def test_a_taller_neighbour_on_the_camera_side_refuses_the_pick() -> None:
    # Tool pointing down: its -y axis (the camera's side) is base +y. A box 10 cm taller than
    # the target, 7.5 cm beside it there, reaches the camera body (10 cm up the tool, 7.5 cm
    # aside) during the approach, but not the cup, nor the lifted tool on its way out.
    tall = (_slab((0.45, 0.075, 0.15), (0.03, 0.02)), 3)
    with pytest.raises(SafetyError, match=r'tool body shape 1.*another object'):
        _plan(_scene(TABLE, TOP, tall))
    # The same box as near the cup but ahead of it (+x), off the camera's side and away from
    # the way to the place pose, is clear.
    ahead = (_slab((0.45 + 0.075, 0.0, 0.15), (0.02, 0.03)), 3)
    _plan(_scene(TABLE, TOP, ahead))


def test_a_neighbour_above_the_cup_edge_refuses_the_contact() -> None:
    # An overhang 2 cm above the target surface whose edge is 5 mm beyond the cup's rim.
    edge = SAFETY.cup_radius_m + 0.005
    overhang = (_slab((0.45 - edge - 0.02, 0.0, 0.07), (0.02, 0.02)), 3)
    with pytest.raises(SafetyError, match=r'^(pre_grasp|contact): .*the cup'):
        _plan(_scene(TABLE, TOP, overhang))


def test_the_diagonal_descent_from_the_observe_pose_is_checked() -> None:
    # The target is far from the observe pose; a tall object stands on the straight line
    # between the two, away from the approach: only the move to pre-grasp meets it.
    target = np.array([0.6, -0.25, 0.05])
    top = (_slab(target, (0.03, 0.03)), 2)
    middle = 0.5 * (OBSERVE[:3] + target + [0.0, 0.0, 0.10])
    tower = (_slab((middle[0], middle[1], middle[2] - 0.02), (0.03, 0.03)), 3)
    with pytest.raises(SafetyError, match=r'^pre_grasp: '):
        _plan(_scene(TABLE, top, tower), target)
    _plan(_scene(TABLE, top), target)


def test_a_few_flying_pixels_do_not_block_but_a_surface_does() -> None:
    speckle = (np.tile(TARGET + np.array([0.0, 0.0, 0.05]), (MIN_OBSTACLE_POINTS - 1, 1)), 0)
    _plan(_scene(TABLE, TOP, speckle))
    blob = (np.tile(TARGET + np.array([0.0, 0.0, 0.05]), (MIN_OBSTACLE_POINTS, 1)), 0)
    with pytest.raises(SafetyError, match='in the path of the cup'):
        _plan(_scene(TABLE, TOP, blob))


def test_the_sweep_misses_no_point_the_tool_passes_through() -> None:
    """
    Soundness: wherever a dense sweep of the unenlarged tool boxes holds a cluster of points,
    check_clearance refuses, on random moves (turns included) and random clusters.
    """
    rng = np.random.default_rng(3)
    boxes = tool_boxes(SAFETY)
    refused = 0
    for _ in range(60):
        start = np.concatenate([rng.uniform([0.3, -0.2, 0.15], [0.6, 0.2, 0.35]),
                                rotvec_to_matrix_free(rng)])
        end = np.concatenate([rng.uniform([0.3, -0.2, 0.15], [0.6, 0.2, 0.35]),
                              rotvec_to_matrix_free(rng)])
        t = rng.uniform()
        pose = interpolate_pose(start, end, t)
        _, lo, hi = boxes[rng.integers(len(boxes))]
        local = rng.uniform(lo, hi)  # a point inside the tool there ...
        world = pose[:3] + rotvec_to_matrix(pose[3:6]) @ local
        cluster = world + rng.normal(0.0, 2e-4, (MIN_OBSTACLE_POINTS, 3))  # ... and around it
        with pytest.raises(SafetyError):
            check_clearance(start, end, cluster, SAFETY, 'move')
        refused += 1
        # Far from the whole path, the same cluster is clear.
        check_clearance(start, end, cluster + np.array([0.0, 0.0, 1.0]), SAFETY, 'move')
    assert refused == 60


def rotvec_to_matrix_free(rng: np.random.Generator) -> np.ndarray:
    """A rotation vector within 30 degrees of straight down, about a random axis."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    from scipy.spatial.transform import Rotation

    turn = Rotation.from_rotvec(axis * np.radians(rng.uniform(0.0, 30.0)))
    return (turn * Rotation.from_rotvec([np.pi, 0.0, 0.0])).as_rotvec()


def test_the_clearer_checks_the_selection_cloud_and_nothing_moves() -> None:
    tall = (_slab((0.45, 0.075, 0.15), (0.03, 0.02)), 3)
    scene = _scene(TABLE, TOP, tall)
    cam = transform_points(invert_transform(T_BASE_CAM), TARGET)
    candidates = GraspCandidates(np.ones(1), cam[None], DOWN_CAM[None], np.array([2]))
    selection = GraspSelection(candidates, (), 1, None, None, scene.points_cam, scene.labels)
    robot = SimRobot(SAFETY, start_pose=OBSERVE)
    robot.connect()
    clearer = TableClearer(PickController(robot, SETUP), ClearConfig())
    attempt = clearer.pick(selection, OBSERVE)
    assert attempt is not None and not attempt.ok and attempt.outcome.stage == 'plan'
    assert 'another object stands in the way' in attempt.outcome.reason
    assert robot.commands == ['connect']  # refused before any command


def test_scene_cloud_rejects_bad_shapes() -> None:
    with pytest.raises(ValueError, match=r'shape \(N, 3\)'):
        SceneCloud(np.zeros((4, 2)), np.zeros(4))
    with pytest.raises(ValueError, match='labels'):
        SceneCloud(np.zeros((4, 3)), np.zeros(3))
