"""
A kinematic robot for tests and for running the pick without an arm.

:class:`SimRobot` moves instantly in wall time but advances its fake :class:`SimClock` by each
move's duration, records every command it receives in :attr:`SimRobot.log` as
``(name, args)``, models a vacuum sensor (vacuum some time after suction on when an object is
under the cup) and injects the faults of :class:`SimFaults`: failing or hanging connects, a
link that drops or stops answering, a protective stop, vacuum never reached or lost.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from moransac_core.geometry.transforms import matrix_to_rotvec, rotvec_to_matrix
from moransac_core.robot.config import PickConfig, SafetyConfig
from moransac_core.robot.errors import (
    ProtectiveStopError,
    RobotConnectionError,
    RobotError,
    RobotTimeoutError,
    VacuumError,
)
from moransac_core.robot.interface import Clock, Robot
from moransac_core.robot.safety import check_motion, check_pose

__all__ = ['MOVEL_ANGULAR_PER_LINEAR', 'SimClock', 'SimFaults', 'SimRobot', 'move_duration_s']

log = logging.getLogger(__name__)


MOVEL_ANGULAR_PER_LINEAR = 4.0
"""URScript ``movel`` turns the tool at this many rad/s per m/s of its speed argument (and
rad/s^2 per m/s^2 of its acceleration), Universal Robots' support on how movel times a move:
the linear and the angular trapezoidal profiles are fitted separately, the longer one sets
the duration and the other is slowed to match."""


def _trapezoid_s(distance: float, speed: float, accel: float) -> float:
    if distance <= 0.0:
        return 0.0
    if distance >= speed**2 / accel:
        return distance / speed + speed / accel
    return 2.0 * math.sqrt(distance / accel)


def move_duration_s(start: np.ndarray, end: np.ndarray, speed_m_s: float,
                    accel_m_s2: float) -> float:
    """
    Duration of a ``movel`` between two UR poses at full speed scaling, as URScript times it.

    The longer of the position's trapezoidal (or triangular) profile at ``speed_m_s`` /
    ``accel_m_s2`` and the rotation's at :data:`MOVEL_ANGULAR_PER_LINEAR` times them. The
    rotation's distance is the larger of the rotation-vector difference (what the controller
    measures) and the true angle between the orientations, so a turn-heavy move is never
    bounded as if it were short.
    """
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    distance = float(np.linalg.norm(end[:3] - start[:3]))
    turn = rotvec_to_matrix(end[3:6]) @ rotvec_to_matrix(start[3:6]).T
    angle = max(float(np.linalg.norm(end[3:6] - start[3:6])),
                float(np.linalg.norm(matrix_to_rotvec(turn))))
    k = MOVEL_ANGULAR_PER_LINEAR
    return max(_trapezoid_s(distance, speed_m_s, accel_m_s2),
               _trapezoid_s(angle, k * speed_m_s, k * accel_m_s2))


class SimClock(Clock):
    """A clock that only moves when told to (by sleeps and simulated moves)."""

    def __init__(self, start_s: float = 0.0) -> None:
        self.t = float(start_s)

    def now(self) -> float:
        """Return the fake time, seconds."""
        return self.t

    def sleep(self, seconds: float) -> None:
        """Advance the fake time by ``seconds`` without waiting."""
        self.t += max(0.0, float(seconds))


@dataclass(frozen=True)
class SimFaults:
    """
    Faults a :class:`SimRobot` injects.

    Move and command counts are 1-based; link faults are one-shot (a reconnect clears them).

    Attributes
    ----------
    fail_connect : the first this many connects raise RobotConnectionError.
    hang_connect : the first this many connects raise RobotTimeoutError, as a listener that
        never answers does after the connect timeout.
    drop_after_commands : after this many commands the link drops; the next call raises
        RobotConnectionError.
    drop_on_move : this move stops halfway and the link drops (RobotConnectionError).
    hang_on_move : the server stops answering during this move (RobotTimeoutError).
    protective_stop_on_move : this move stops halfway in a protective stop; every later move
        raises ProtectiveStopError until :meth:`SimRobot.clear_protective_stop`.
    refuse_on_move : the controller refuses this move (a bare RobotError, as ur_rtde's
        ``moveL`` returning false without a stop the code recognises).
    vacuum_never : the sensor never reports vacuum.
    vacuum_lost_after_s : vacuum is lost this long after it was reached.
    stuck_after_release : the cup keeps its seal after suction off (no vent): the object
        stays on until a blow-off pulse.

    """

    fail_connect: int = 0
    hang_connect: int = 0
    drop_after_commands: int | None = None
    drop_on_move: int | None = None
    hang_on_move: int | None = None
    protective_stop_on_move: int | None = None
    refuse_on_move: int | None = None
    vacuum_never: bool = False
    vacuum_lost_after_s: float | None = None
    stuck_after_release: bool = False


class SimRobot(Robot):
    """
    A kinematic robot that records every command.

    Parameters
    ----------
    safety : every move is checked against it first (SafetyError, nothing recorded).
    start_pose : (6,) initial TCP pose; the default :class:`PickConfig` observe pose.
    faults : what to break.
    object_present : whether an object is under the cup when it touches with suction on: a
        flag, or a predicate of the (6,) TCP pose at that moment.
    vacuum_rise_s : time from the cup touching with suction on to vacuum, with an object
        under it.
    surface_z_m : the top of the object (base z): the cup touches when the TCP is at or
        below it, and :meth:`move_until_contact` stops where its path reaches it. None: the
        cup touches at the end of every move (a contact move's end is the contact), never
        during one.
    clock : the fake clock (one is made when omitted).
    connect_timeout_s : how long a hanging connect takes on the fake clock.

    """

    def __init__(self, safety: SafetyConfig | None = None,
                 start_pose: object = None,
                 faults: SimFaults | None = None,
                 object_present: bool | Callable[[np.ndarray], bool] = True,
                 vacuum_rise_s: float = 0.05, clock: SimClock | None = None,
                 connect_timeout_s: float = 5.0, surface_z_m: float | None = None) -> None:
        self.safety = safety if safety is not None else SafetyConfig()
        self.faults = faults if faults is not None else SimFaults()
        self.clock = clock if clock is not None else SimClock()
        self.object_present = object_present
        self.vacuum_rise_s = float(vacuum_rise_s)
        self.surface_z_m = None if surface_z_m is None else float(surface_z_m)
        self.connect_timeout_s = float(connect_timeout_s)
        start = PickConfig().observe_pose if start_pose is None else start_pose
        self.pose = np.asarray(start, dtype=float).copy()
        #: Every command received, in order: ``(name, args)``.
        self.log: list[tuple[str, tuple[Any, ...]]] = []
        self.suction_on = False
        self.protective_stopped = False
        #: The payload last set, ``(mass_kg, cog_m)``; None before any.
        self.payload: tuple[float, tuple[float, ...]] | None = None
        self._connected = False
        self._link_fault_used: set[str] = set()
        self._connects = 0
        self._moves = 0
        self._watching_vacuum = False
        self._commands = 0
        self._grip_at: float | None = None  # fake time vacuum is (or would be) reached
        self._in_air = False  # without a surface model: during a contact move
        self._io_only = False  # connect_io's link: outputs and reads, no moves

    @property
    def commands(self) -> list[str]:
        """The names in :attr:`log`, in order."""
        return [name for name, _ in self.log]

    @property
    def is_connected(self) -> bool:
        """See :meth:`Robot.is_connected`."""
        return self._connected

    @property
    def is_motion_ready(self) -> bool:
        """See :meth:`Robot.is_motion_ready`."""
        return self._connected and not self._io_only

    def connect(self) -> None:
        """See :meth:`Robot.connect`."""
        self._open('connect')
        self._io_only = False

    def connect_io(self) -> None:
        """See :meth:`Robot.connect_io`: moves are refused until :meth:`connect`."""
        if self._connected:
            return
        self._open('connect_io')
        self._io_only = True

    def _open(self, name: str) -> None:
        self._connects += 1
        if self._connects <= self.faults.hang_connect:
            self.clock.sleep(self.connect_timeout_s)
            raise RobotTimeoutError(f'sim: connect did not answer within '
                                    f'{self.connect_timeout_s} s')
        if self._connects <= self.faults.hang_connect + self.faults.fail_connect:
            raise RobotConnectionError('sim: connection refused')
        self._connected = True
        self.log.append((name, ()))

    def close(self) -> None:
        """See :meth:`Robot.close`."""
        if self._connected:
            self.log.append(('close', ()))
        self._connected = False

    def clear_protective_stop(self) -> None:
        """Do what a person does on the pendant after a protective stop."""
        self.protective_stopped = False

    def _link(self) -> None:
        """Raise if the link is down, or drops now."""
        if not self._connected:
            raise RobotConnectionError('sim: not connected')
        limit = self.faults.drop_after_commands
        if (limit is not None and self._commands >= limit
                and 'drop_after' not in self._link_fault_used):
            self._link_fault_used.add('drop_after')
            self._connected = False
            raise RobotConnectionError(f'sim: connection dropped after {limit} commands')

    def _motion_link(self) -> None:
        """Raise unless connected for motion (moves and the payload need the control link)."""
        if self._connected and self._io_only:
            raise RobotConnectionError('sim: connected for I/O only (connect_io); connect() '
                                       'before moving')

    def _record(self, name: str, *args: object) -> None:
        self._link()
        self.log.append((name, args))
        self._commands += 1

    def tcp_pose(self) -> np.ndarray:
        """See :meth:`Robot.tcp_pose`."""
        self._link()
        return self.pose.copy()

    def watch_vacuum(self, on: bool) -> None:
        """See :meth:`Robot.watch_vacuum` (checked when each move ends)."""
        self._watching_vacuum = bool(on)

    def move_linear(self, pose: object, speed_m_s: float, accel_m_s2: float) -> None:
        """See :meth:`Robot.move_linear`."""
        target = check_pose(pose, self.safety, 'move_linear')
        check_motion(speed_m_s, accel_m_s2, self.safety, 'move_linear')
        self._motion_link()
        self._record('move_linear', tuple(float(v) for v in target), float(speed_m_s),
                     float(accel_m_s2))
        self._moves += 1
        if self.protective_stopped:
            raise ProtectiveStopError('sim: protective stop active; clear it on the pendant')
        k, faults = self._moves, self.faults
        halfway = self.pose.copy()
        halfway[:3] = 0.5 * (self.pose[:3] + target[:3])
        duration = move_duration_s(self.pose, target, speed_m_s, accel_m_s2)
        if k == faults.refuse_on_move:
            raise RobotError(f'sim: moveL failed (move {k} refused by the controller)')
        if k == faults.protective_stop_on_move:
            self.clock.sleep(duration / 2)
            self.pose, self.protective_stopped = halfway, True
            raise ProtectiveStopError(f'sim: protective stop during move {k}')
        if k == faults.drop_on_move and 'drop_move' not in self._link_fault_used:
            self._link_fault_used.add('drop_move')
            self.clock.sleep(duration / 2)
            self.pose, self._connected = halfway, False
            raise RobotConnectionError(f'sim: connection dropped during move {k}')
        self.clock.sleep(duration)
        self.pose = target.copy()
        self._touch()
        if self._watching_vacuum and not self.vacuum_ok():  # checked once, at the end
            raise VacuumError(f'sim: vacuum lost during move {k}')
        if k == faults.hang_on_move and 'hang_move' not in self._link_fault_used:
            self._link_fault_used.add('hang_move')
            self._connected = False
            raise RobotTimeoutError(f'sim: no answer during move {k}')

    def move_until_contact(self, pose: object, speed_m_s: float, accel_m_s2: float,
                           mode: str, force_n: float = 15.0) -> bool:
        """
        See :meth:`Robot.move_until_contact`.

        With ``surface_z_m`` the move stops where its path first reaches the surface, with an
        object there (True); else it ends at ``pose``, where the cup touches (False).
        """
        if mode not in ('vacuum', 'force'):
            raise ValueError(f"contact mode must be 'vacuum' or 'force', got {mode!r}")
        self._motion_link()
        self._grip_at = None if self._grip_at is None or self.clock.now() < self._grip_at \
            else self._grip_at  # a seal already made stays; one pending was in the air
        start = self.pose.copy()
        surface = self.surface_z_m
        end = np.asarray(pose, dtype=float)
        stop_at = None
        if surface is not None and start[2] > surface >= end[2]:
            fraction = (start[2] - surface) / (start[2] - end[2])
            stop_at = start.copy()
            stop_at[:3] = start[:3] + fraction * (end[:3] - start[:3])
            present = self.object_present
            if not (present(stop_at.copy()) if callable(present) else bool(present)):
                stop_at = None  # nothing there to push on or seal
        self._in_air = True
        try:
            if stop_at is None:
                self.move_linear(pose, speed_m_s, accel_m_s2)
                return False
            check_pose(pose, self.safety, 'move_until_contact')  # the whole move is checked
            self.move_linear(stop_at, speed_m_s, accel_m_s2)
            return True
        finally:
            self._in_air = False
            self._touch()

    def _touching(self) -> bool:
        if self.surface_z_m is not None:
            return bool(self.pose[2] <= self.surface_z_m + 1e-9)
        return not self._in_air

    def _touch(self) -> None:
        """Start the seal when the cup touches an object with suction on."""
        if not self.suction_on or self._grip_at is not None or not self._touching():
            return
        present = self.object_present
        under_cup = present(self.pose.copy()) if callable(present) else bool(present)
        if under_cup and not self.faults.vacuum_never:
            self._grip_at = self.clock.now() + self.vacuum_rise_s

    def suction(self, on: bool) -> None:
        """See :meth:`Robot.suction`."""
        self._record('suction', bool(on))
        was_on = self.suction_on
        self.suction_on = bool(on)
        if not on:
            if not (self.faults.stuck_after_release and self.vacuum_ok()):
                self._grip_at = None
        elif not was_on:
            self._touch()

    def blow_off(self, on: bool) -> None:
        """See :meth:`Robot.blow_off`: a pulse frees a cup stuck after the release."""
        self._record('blow_off', bool(on))
        if on and not self.suction_on:
            self._grip_at = None

    def vacuum_ok(self) -> bool:
        """See :meth:`Robot.vacuum_ok`."""
        self._link()
        stuck = self.faults.stuck_after_release and not self.suction_on
        if self._grip_at is None or not (self.suction_on or stuck):
            return False
        since = self.clock.now() - self._grip_at
        lost_after = self.faults.vacuum_lost_after_s
        return since >= 0 and (lost_after is None or since < lost_after)

    def set_payload(self, mass_kg: float, cog_m: Sequence[float]) -> None:
        """See :meth:`Robot.set_payload`: recorded in :attr:`payload`."""
        self._motion_link()
        self._record('set_payload', float(mass_kg), tuple(float(v) for v in cog_m))
        self.payload = (float(mass_kg), tuple(float(v) for v in cog_m))

    def stop(self) -> None:
        """See :meth:`Robot.stop`."""
        self._record('stop')
