"""
Motions besides ``movel`` and the pose algebra they need.

A stop that brakes along the path (:class:`BrakingMove`), a tool-speed move
(:class:`SpeedMove`, the ``speedl`` of ``moveUntilContact``), and ``pose_trans`` /
``pose_inv`` on UR poses (rotation vectors).

Every motion answers ``pose(t)``, ``done(t)``, ``speed(t)`` (path speed, m/s of emulator time),
``direction`` (the 6-vector the pose changes by per metre of path) and ``target`` (where it
comes to rest, for ``target_TCP_pose``). Pure Python, as the rest of the emulator.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

__all__ = [
    'BrakingMove', 'Matrix', 'SpeedMove', 'brake', 'matrix_to_rotvec', 'pose_inv', 'pose_trans',
    'rotvec_to_matrix',
]

Matrix = list[list[float]]


def rotvec_to_matrix(rotvec: Sequence[float]) -> Matrix:
    """Return the 3x3 rotation of a rotation vector (Rodrigues)."""
    angle = math.sqrt(sum(v * v for v in rotvec))
    if angle < 1e-12:
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    x, y, z = (v / angle for v in rotvec)
    c, s, t = math.cos(angle), math.sin(angle), 1.0 - math.cos(angle)
    return [[t * x * x + c, t * x * y - s * z, t * x * z + s * y],
            [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
            [t * x * z - s * y, t * y * z + s * x, t * z * z + c]]


def matrix_to_rotvec(m: Matrix) -> list[float]:
    """Return the rotation vector of a 3x3 rotation (angle in [0, pi])."""
    cos_angle = max(-1.0, min(1.0, (m[0][0] + m[1][1] + m[2][2] - 1.0) / 2.0))
    angle = math.acos(cos_angle)
    if angle < 1e-12:
        return [0.0, 0.0, 0.0]
    if math.pi - angle < 1e-6:  # near pi: the axis from the diagonal
        axis = [math.sqrt(max(0.0, (m[i][i] + 1.0) / 2.0)) for i in range(3)]
        k = max(range(3), key=lambda i: axis[i])
        for i in range(3):
            if i != k:
                axis[i] = math.copysign(axis[i], m[k][i] + m[i][k])
        return [angle * a for a in axis]
    s = 2.0 * math.sin(angle)
    return [angle * (m[2][1] - m[1][2]) / s, angle * (m[0][2] - m[2][0]) / s,
            angle * (m[1][0] - m[0][1]) / s]


def _mul(a: Matrix, b: Matrix) -> Matrix:
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def pose_trans(p_from: Sequence[float], p_from_to: Sequence[float]) -> list[float]:
    """URScript's ``pose_trans``: ``p_from_to`` expressed in ``p_from``'s frame, in base."""
    r = rotvec_to_matrix(p_from[3:6])
    position = [p_from[i] + sum(r[i][k] * p_from_to[k] for k in range(3)) for i in range(3)]
    return position + matrix_to_rotvec(_mul(r, rotvec_to_matrix(p_from_to[3:6])))


def pose_inv(pose: Sequence[float]) -> list[float]:
    """URScript's ``pose_inv``."""
    rt = [list(row) for row in zip(*rotvec_to_matrix(pose[3:6]), strict=True)]
    position = [-sum(rt[i][k] * pose[k] for k in range(3)) for i in range(3)]
    return position + matrix_to_rotvec(rt)


@dataclass
class BrakingMove:
    """
    A stop (``stopl(a)``, a safety stop, the watchdog's stop).

    From ``start`` at path speed ``v0`` the pose goes on along ``direction`` (per metre) while
    the speed falls at ``decel`` to zero, after ``v0**2 / (2 decel)`` metres, ``v0 / decel``
    emulator seconds from ``t0``.
    """

    start: list[float]
    direction: list[float]
    v0: float
    decel: float
    t0: float

    @property
    def stop_time_s(self) -> float:
        """Emulator seconds from the stop to rest."""
        return self.v0 / self.decel if self.v0 > 0 and self.decel > 0 else 0.0

    @property
    def stop_distance_m(self) -> float:
        """Path metres from the stop to rest."""
        return 0.5 * self.v0 * self.stop_time_s

    def _travelled(self, t: float) -> float:
        tau = min(max(0.0, t - self.t0), self.stop_time_s)
        return self.v0 * tau - 0.5 * self.decel * tau * tau

    def pose(self, t: float) -> list[float]:
        """Return the pose at emulator time ``t``."""
        s = self._travelled(t)
        return [p + s * d for p, d in zip(self.start, self.direction, strict=True)]

    def speed(self, t: float) -> float:
        """Return the path speed at ``t``."""
        return max(0.0, self.v0 - self.decel * max(0.0, t - self.t0))

    def done(self, t: float) -> bool:
        """Return True once at rest."""
        return t - self.t0 >= self.stop_time_s

    @property
    def target(self) -> list[float]:
        """Where the arm comes to rest."""
        return self.pose(self.t0 + self.stop_time_s)


@dataclass
class SpeedMove:
    """
    ``speedl(xd, a)``: a tool-speed move.

    From rest at ``start`` the tool speed ramps at ``accel`` up to ``|xd|`` (the norm of its
    linear part) and holds it, along ``xd``, until stopped.
    """

    start: list[float]
    xd: list[float]
    accel: float
    t0: float
    _norm: float = field(init=False)

    def __post_init__(self) -> None:
        self._norm = math.sqrt(sum(v * v for v in self.xd[:3]))

    @property
    def direction(self) -> list[float]:
        """Pose change per metre of path."""
        return [v / self._norm for v in self.xd] if self._norm > 0 else [0.0] * 6

    def _travelled(self, t: float) -> float:
        tau = max(0.0, t - self.t0)
        if self._norm <= 0:
            return 0.0
        if self.accel <= 0:
            return self._norm * tau
        ramp = self._norm / self.accel
        if tau <= ramp:
            return 0.5 * self.accel * tau * tau
        return 0.5 * self._norm * ramp + self._norm * (tau - ramp)

    def pose(self, t: float) -> list[float]:
        """Return the pose at emulator time ``t``."""
        s = self._travelled(t)
        return [p + s * d for p, d in zip(self.start, self.direction, strict=True)]

    def speed(self, t: float) -> float:
        """Return the path speed at ``t``."""
        if self.accel <= 0:
            return self._norm
        return min(self._norm, self.accel * max(0.0, t - self.t0))

    def done(self, t: float) -> bool:
        """Never: a speed move runs until something stops it."""
        return False

    @property
    def target(self) -> list[float]:
        """A speed move has no target; ``target_TCP_pose`` follows the pose."""
        return list(self.start)


def brake(motion: object, t: float, decel: float) -> BrakingMove | None:
    """
    Return a :class:`BrakingMove` that takes over ``motion`` at time ``t``.

    ``motion`` is any motion of this package; None when it is at rest already (or moves only its
    orientation: stopped at once).
    """
    pose = motion.pose(t)  # type: ignore[attr-defined]
    speed = float(motion.speed(t))  # type: ignore[attr-defined]
    direction = list(motion.direction)  # type: ignore[attr-defined]
    if speed <= 1e-9 or not any(direction[:3]) or decel <= 0:
        return None
    return BrakingMove(list(pose), direction, speed, float(decel), t)
