"""
The UR arms' kinematics: forward and closed-form inverse, for a reach check before a move.

Universal Robots publish the Denavit-Hartenberg parameters of each arm (``DH``); the inverse
is the closed form of K. P. Hawkins, *Analytic Inverse Kinematics for the Universal Robots
UR-5/UR-10 Arms* (2013): up to eight joint solutions for a flange pose. A pose the arm cannot
reach has none. Joint limits (±360 degrees on every joint of a CB3 UR5) and self-collision are
not modelled: the check is the geometric reach, which is what a box-shaped workspace misses at
its far corners.

Poses are in the controller's base frame (``getActualTCPPose``'s), the flange with the TCP
offset taken off (:func:`flange_pose`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from moransac_core.geometry.transforms import invert_transform, pose_to_matrix

__all__ = ['DH', 'ArmDH', 'flange_pose', 'forward_kinematics', 'inverse_kinematics',
           'reachable']

_SOLVED_M = 1e-6  # a solution must reproduce the pose this closely (metres, and radians)


@dataclass(frozen=True)
class ArmDH:
    """The Denavit-Hartenberg lengths of a UR arm (m); the twists: pi/2, 0, 0, pi/2, -pi/2, 0."""

    d1: float
    a2: float
    a3: float
    d4: float
    d5: float
    d6: float


#: Universal Robots' published parameters, by model name.
DH: dict[str, ArmDH] = {
    'ur3': ArmDH(0.1519, -0.24365, -0.21325, 0.11235, 0.08535, 0.0819),
    'ur5': ArmDH(0.089159, -0.425, -0.39225, 0.10915, 0.09465, 0.0823),
    'ur10': ArmDH(0.1273, -0.612, -0.5723, 0.163941, 0.1157, 0.0922),
    'ur3e': ArmDH(0.15185, -0.24355, -0.2132, 0.13105, 0.08535, 0.0921),
    'ur5e': ArmDH(0.1625, -0.425, -0.3922, 0.1333, 0.0997, 0.0996),
    'ur10e': ArmDH(0.1807, -0.6127, -0.57155, 0.17415, 0.11985, 0.11655),
}
_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)


def _link(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct],
                     [st, ct * ca, -ct * sa, a * st],
                     [0.0, sa, ca, d],
                     [0.0, 0.0, 0.0, 1.0]])


def _lengths(arm: ArmDH) -> tuple[tuple[float, ...], tuple[float, ...]]:
    return (arm.d1, 0.0, 0.0, arm.d4, arm.d5, arm.d6), (0.0, arm.a2, arm.a3, 0.0, 0.0, 0.0)


def forward_kinematics(q: object, arm: ArmDH) -> np.ndarray:
    """Return the 4x4 flange pose in the base frame for the six joint angles ``q`` (rad)."""
    d, a = _lengths(arm)
    out = np.eye(4)
    for theta, di, ai, alpha in zip(np.asarray(q, dtype=float), d, a, _ALPHA, strict=True):
        out = out @ _link(float(theta), di, ai, alpha)
    return out


def inverse_kinematics(T_base_flange: object, arm: ArmDH) -> np.ndarray:
    """
    Return the joint solutions (n, 6), n from 0 to 8, that put the flange at ``T_base_flange``.

    Each solution is checked by :func:`forward_kinematics`; a pose out of reach has none. At a
    wrist singularity (joint 5 at 0 or pi) joint 6 is set to 0 (any value would do).
    """
    return np.array(list(_solutions(np.asarray(T_base_flange, dtype=float), arm))).reshape(-1, 6)


def _solutions(T: np.ndarray, arm: ArmDH) -> Iterator[np.ndarray]:
    """Yield the checked joint solutions for the flange pose ``T``, one branch at a time."""
    d1, a2, a3, d4, d6 = arm.d1, arm.a2, arm.a3, arm.d4, arm.d6
    p05 = T @ np.array([0.0, 0.0, -d6, 1.0])
    radius = math.hypot(p05[0], p05[1])
    if radius < d4:
        return  # inside the cylinder about the base axis the shoulder cannot reach
    psi, phi = math.atan2(p05[1], p05[0]), math.acos(d4 / radius)
    for theta1 in (psi + phi + math.pi / 2, psi - phi + math.pi / 2):
        s1, c1 = math.sin(theta1), math.cos(theta1)
        cos5 = (T[0, 3] * s1 - T[1, 3] * c1 - d4) / d6
        if abs(cos5) > 1.0 + 1e-12:
            continue
        angle5 = math.acos(max(-1.0, min(1.0, cos5)))
        for theta5 in (angle5, -angle5):
            s5 = math.sin(theta5)
            if abs(s5) < 1e-10:
                theta6 = 0.0
            else:
                theta6 = math.atan2((-T[0, 1] * s1 + T[1, 1] * c1) / s5,
                                    (T[0, 0] * s1 - T[1, 0] * c1) / s5)
            T01 = _link(theta1, d1, 0.0, _ALPHA[0])
            T46 = _link(theta5, arm.d5, 0.0, _ALPHA[4]) @ _link(theta6, d6, 0.0, _ALPHA[5])
            T14 = invert_transform(T01) @ T @ invert_transform(T46)
            x, y = T14[0, 3], T14[1, 3]  # the wrist's origin in the plane of joints 2 to 4
            cos3 = (x * x + y * y - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
            if abs(cos3) > 1.0 + 1e-12:
                continue
            angle3 = math.acos(max(-1.0, min(1.0, cos3)))
            for theta3 in (angle3, -angle3):
                theta2 = math.atan2(-y, -x) - math.asin(
                    max(-1.0, min(1.0, -a3 * math.sin(theta3) / math.hypot(x, y))))
                T13 = _link(theta2, 0.0, a2, _ALPHA[1]) @ _link(theta3, 0.0, a3, _ALPHA[2])
                T34 = invert_transform(T13) @ T14
                theta4 = math.atan2(T34[1, 0], T34[0, 0])
                q = np.array([theta1, theta2, theta3, theta4, theta5, theta6])
                q = (q + math.pi) % (2.0 * math.pi) - math.pi
                if np.abs(forward_kinematics(q, arm) - T).max() <= _SOLVED_M:
                    yield q


def flange_pose(tcp_pose: object, tcp_offset: object) -> np.ndarray:
    """Return the 4x4 flange pose of the (6,) TCP pose ``tcp_pose``, (6,) ``tcp_offset`` on."""
    flange: np.ndarray = pose_to_matrix(tcp_pose) @ invert_transform(pose_to_matrix(tcp_offset))
    return flange


def reachable(tcp_pose: object, tcp_offset: object, arm: ArmDH) -> bool:
    """Return True when the arm can put its TCP at the (6,) ``tcp_pose`` (one IK solution)."""
    return next(_solutions(flange_pose(tcp_pose, tcp_offset), arm), None) is not None
