"""UR pose vectors and transforms: closed forms against their naive twins and scipy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from moransac_core.geometry.transforms import (
    as_transform,
    invert_transform,
    matrix_to_pose,
    matrix_to_rotvec,
    pose_from_approach,
    pose_to_matrix,
    quaternion_to_matrix,
    rotation_from_approach,
    rotvec_to_matrix,
    rotvec_to_matrix_naive,
    transform_points,
)

# Angles where textbook formulas break: zero, tiny, ordinary, the 120-degree switch, near pi.
ANGLES = [0.0, 1e-9, 1e-5, 0.3, 2.0, 2.0944, 2.5, math.pi - 1e-3, math.pi - 1e-7,
          math.pi - 1e-12, math.pi]


def _axes(rng: np.random.Generator, n: int) -> np.ndarray:
    axes = rng.normal(size=(n, 3))
    axes[:3] = np.eye(3)  # the base axes themselves
    return axes / np.linalg.norm(axes, axis=1, keepdims=True)


@pytest.mark.parametrize('angle', ANGLES)
def test_rotvec_to_matrix_matches_naive_and_scipy(angle: float) -> None:
    for axis in _axes(np.random.default_rng(1), 8):
        r = axis * angle
        R = rotvec_to_matrix(r)
        np.testing.assert_allclose(R, rotvec_to_matrix_naive(r), atol=1e-12)
        np.testing.assert_allclose(R, Rotation.from_rotvec(r).as_matrix(), atol=1e-12)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)


@pytest.mark.parametrize('angle', ANGLES)
def test_matrix_to_rotvec_round_trips(angle: float) -> None:
    for axis in _axes(np.random.default_rng(2), 8):
        R = Rotation.from_rotvec(axis * angle).as_matrix()
        r = matrix_to_rotvec(R)
        assert np.linalg.norm(r) <= math.pi + 1e-12
        np.testing.assert_allclose(rotvec_to_matrix(r), R, atol=1e-9)
        if angle < math.pi - 1e-3:  # unique there; at pi, r and -r are the same rotation
            np.testing.assert_allclose(r, axis * angle, atol=1e-9)


def test_matrix_to_rotvec_of_the_ur_look_down_pose() -> None:
    r = matrix_to_rotvec(np.diag([1.0, -1.0, -1.0]))
    np.testing.assert_allclose(np.abs(r), [math.pi, 0, 0], atol=1e-12)


def test_pose_matrix_round_trip_and_inverse() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        pose = np.concatenate([rng.uniform(-1, 1, 3), _axes(rng, 4)[3] * rng.uniform(0, 3.1)])
        T = pose_to_matrix(pose)
        np.testing.assert_allclose(matrix_to_pose(T), pose, atol=1e-10)
        np.testing.assert_allclose(invert_transform(T) @ T, np.eye(4), atol=1e-12)
        np.testing.assert_allclose(as_transform(pose), T)
        np.testing.assert_allclose(as_transform(T), T)
        points = rng.normal(size=(5, 3))
        np.testing.assert_allclose(transform_points(T, points),
                                   (T[:3, :3] @ points.T).T + T[:3, 3])


def test_quaternion_matches_scipy() -> None:
    rng = np.random.default_rng(4)
    for q in rng.normal(size=(10, 4)):
        np.testing.assert_allclose(quaternion_to_matrix(q),
                                   Rotation.from_quat(q / np.linalg.norm(q)).as_matrix(),
                                   atol=1e-12)


def test_rotation_from_approach_is_a_right_handed_frame_on_the_approach() -> None:
    rng = np.random.default_rng(5)
    for approach, yaw_ref in zip(rng.normal(size=(20, 3)), rng.normal(size=(20, 3)),
                                 strict=True):
        R = rotation_from_approach(approach, yaw_ref)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(R[:, 2], approach / np.linalg.norm(approach), atol=1e-12)
        assert R[:, 0] @ yaw_ref >= 0 and abs(R[:, 1] @ yaw_ref) < 1e-9


def test_rotation_from_approach_falls_back_when_yaw_ref_is_parallel() -> None:
    R = rotation_from_approach([1.0, 0, 0], yaw_ref=[2.0, 0, 0])
    np.testing.assert_allclose(R[:, 2], [1, 0, 0])
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    with pytest.raises(ValueError, match='approach must not be zero'):
        rotation_from_approach([0.0, 0, 0])


def test_pose_from_approach_straight_down_is_the_ur_look_down_pose() -> None:
    pose = pose_from_approach([0.4, 0.1, 0.05], [0, 0, -1.0], yaw_ref=[1.0, 0, 0])
    np.testing.assert_allclose(pose[:3], [0.4, 0.1, 0.05])
    np.testing.assert_allclose(pose_to_matrix(pose)[:3, :3], np.diag([1.0, -1, -1]),
                               atol=1e-12)


def test_bad_shapes_are_value_errors() -> None:
    with pytest.raises(ValueError, match='pose must be 6'):
        pose_to_matrix([1, 2, 3])
    with pytest.raises(ValueError, match=r'\(6,\) UR pose or a \(4, 4\)'):
        as_transform(np.zeros((3, 3)))
