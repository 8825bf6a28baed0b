"""
What a robot backend offers the pick.

It offers a TCP pose, linear moves, a suction output, a vacuum input and a stop.

Every method either does what it says or raises a
:class:`~moransac_core.robot.errors.RobotError`; none returns a failure flag. Moves block until
the arm is there. Backends check every move against their
:class:`~moransac_core.robot.config.SafetyConfig` before sending it (the pick also checks its
whole plan first). Used as a context manager a robot connects on entry; on exit it stops and
switches suction off when the block raised, and always closes.
"""

from __future__ import annotations

import logging
import time
from abc import ABC, abstractmethod
from collections.abc import Sequence
from types import TracebackType

import numpy as np

from moransac_core.robot.errors import RobotError

__all__ = ['CONTACT_MODES', 'Clock', 'Robot']

log = logging.getLogger(__name__)

CONTACT_MODES = ('position', 'vacuum', 'force')
"""How a pick's approach finds the surface (``PickConfig.contact``): ``'position'`` goes to
``push_depth_m`` past the estimated surface; ``'vacuum'`` (suction on before the approach)
and ``'force'`` go up to ``contact_overtravel_m`` past it and stop at the seal or the push
(:meth:`Robot.move_until_contact`)."""


class Clock:
    """Wall time for waits and timeouts; the simulator swaps in a fake one."""

    def now(self) -> float:
        """Seconds on a monotonic clock."""
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        """Wait ``seconds``."""
        time.sleep(max(0.0, seconds))


class Robot(ABC):
    """
    A robot arm with a suction cup.

    Poses are UR pose vectors ``[x, y, z, rx, ry, rz]`` of the TCP in the base frame (metres,
    rotation vector in radians).
    """

    #: What waits and timeouts are measured with.
    clock: Clock = Clock()

    @property
    @abstractmethod
    def is_connected(self) -> bool:
        """True while the backend believes its link to the robot works."""

    @property
    def is_live(self) -> bool:
        """True when commands reach a real arm (a connected-for-real ur_rtde backend)."""
        return False

    @property
    def is_motion_ready(self) -> bool:
        """True when connected with what moves need, not only :meth:`connect_io`'s link."""
        return self.is_connected

    @abstractmethod
    def connect(self) -> None:
        """
        Open the link for motion (bounded in time).

        Raise RobotConnectionError or RobotTimeoutError. A link :meth:`connect_io` opened is
        opened again in full.
        """

    def connect_io(self) -> None:
        """
        Open what reading inputs and switching outputs needs, without taking the arm.

        For a release after an abort: on a UR no control script is uploaded (which would stop a
        program on the pendant and take the arm) and moves are refused until :meth:`connect`.
        A connected robot is left as it is. Backends without the distinction connect in full.
        """
        if not self.is_connected:
            self.connect()

    @abstractmethod
    def close(self) -> None:
        """Close the link; never raises. Outputs keep their level on a UR."""

    def reconnect(self) -> None:
        """Close and connect again, with fresh connections."""
        self.close()
        self.connect()

    @abstractmethod
    def tcp_pose(self) -> np.ndarray:
        """Return the (6,) actual TCP pose."""

    @abstractmethod
    def move_linear(self, pose: object, speed_m_s: float, accel_m_s2: float) -> None:
        """Move the TCP linearly (in tool space) to the (6,) ``pose``, blocking until there."""

    def move_until_contact(self, pose: object, speed_m_s: float, accel_m_s2: float,
                           mode: str, force_n: float = 15.0) -> bool:
        """
        Move linearly toward ``pose`` and stop at the first contact.

        Return True when contact stopped the move, False when it reached ``pose`` without one.

        ``mode`` (one of :data:`CONTACT_MODES` but ``'position'``): ``'vacuum'``, the vacuum
        sensor seals (suction must be on); ``'force'``, the TCP force differs from its value
        at the start of the move by more than ``force_n`` newtons. A backend that cannot
        watch during a move moves to ``pose`` and returns False (the pick then waits for the
        vacuum there, as with ``'position'``).
        """
        if mode not in CONTACT_MODES[1:]:
            raise ValueError(f'contact mode must be one of {CONTACT_MODES[1:]}, got {mode!r}')
        self.move_linear(pose, speed_m_s, accel_m_s2)
        return False

    @abstractmethod
    def suction(self, on: bool) -> None:
        """Switch the suction ejector on or off."""

    def blow_off(self, on: bool) -> None:
        """
        Switch the blow-off valve (``RobotConfig.blow_off_output_index``) on or off.

        A backend without one raises RobotError.
        """
        raise RobotError(f'{type(self).__name__} has no blow-off output')

    @abstractmethod
    def vacuum_ok(self) -> bool:
        """Return True when the vacuum sensor reports a sealed cup."""

    @abstractmethod
    def stop(self) -> None:
        """Decelerate any motion to rest."""

    def set_payload(self, mass_kg: float, cog_m: Sequence[float]) -> None:
        """
        Tell the controller what the arm carries: ``mass_kg`` at ``cog_m`` (flange frame).

        A backend with no payload to set (the simulated arm keeps a record) does nothing.
        """
        return None

    def watch_vacuum(self, on: bool) -> None:
        """
        While on, every move also watches the vacuum sensor (an object is held).

        A lost seal stops the move and raises VacuumError, instead of being found after the
        move ends. Backends that cannot watch during a move check it when the move ends.
        """
        return None

    def request_stop(self) -> None:
        """
        Stop the move in progress, from another thread.

        The move ends with MotionStoppedError, and moves after it are refused the same way
        until :meth:`clear_stop` (a stop requested between two moves of a pick still ends the
        pick).

        Safe to call at any time and from any thread. Backends whose moves cannot be
        interrupted (the simulated arm's are instantaneous) do nothing.
        """
        return None

    def clear_stop(self) -> None:
        """Allow moves again after :meth:`request_stop` (the start of the next operation)."""
        return None

    def __enter__(self) -> Robot:
        self.connect()
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 traceback: TracebackType | None) -> None:
        if error is not None:
            for name, call in (('stop', self.stop), ('suction off', lambda: self.suction(False))):
                try:
                    call()
                except RobotError as failure:
                    log.error('%s after %s failed: %s', name, type(error).__name__, failure)
        self.close()
