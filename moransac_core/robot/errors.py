"""
Exceptions of the robot layer; each carries a one-line, user-facing message.

Every failure of a robot backend maps to one of these, so a caller can tell a refused target
(:class:`SafetyError`, nothing was sent) from a lost link (:class:`RobotConnectionError`,
:meth:`~moransac_core.robot.interface.Robot.reconnect` may help), a controller that stopped
the arm (:class:`ProtectiveStopError`, a person must clear it) and a grasp that did not hold
(:class:`VacuumError`).
"""

from moransac_core.errors import MoransacError

__all__ = [
    'CellSetupError',
    'DriverMissingError',
    'EmergencyStopError',
    'MotionStoppedError',
    'ProtectiveStopError',
    'RegistersInUseError',
    'ReleaseError',
    'RobotConnectionError',
    'RobotError',
    'RobotTimeoutError',
    'SafeguardStopError',
    'SafetyError',
    'SafetyFaultError',
    'VacuumError',
]


class RobotError(MoransacError):
    """Base class of every error the robot layer raises on purpose."""


class DriverMissingError(RobotError):
    """The backend's driver package (ur_rtde) is not installed."""


class CellSetupError(RobotError):
    """
    The controller's TCP or payload differs from the configuration.

    The settings are ``robot.tcp_offset`` and ``robot.payload_kg``; nothing moves until they
    match, and a reconnect does not help.
    """


class RobotConnectionError(RobotError):
    """The robot cannot be reached, or the link to it was lost; a reconnect may help."""


class RegistersInUseError(RobotConnectionError):
    """
    Another client owns the RTDE input registers ur_rtde needs.

    Such a client is a fieldbus adapter or the UR ROS driver; a reconnect does not help until
    it is stopped.
    """


class RobotTimeoutError(RobotConnectionError):
    """The robot did not answer within its bound (a hung connect or a silent server)."""


class SafetyError(RobotError):
    """A target pose, speed or acceleration was refused before any command was sent."""


class ProtectiveStopError(RobotError):
    """The controller stopped the arm (protective or emergency stop); a person must clear it."""


class SafeguardStopError(ProtectiveStopError):
    """A safeguard input stopped the arm (a light curtain, a door): the cell is not safe."""


class EmergencyStopError(ProtectiveStopError):
    """An emergency stop (system, robot or any) is pressed."""


class SafetyFaultError(ProtectiveStopError):
    """The safety system reports a violation, a fault, recovery mode or a stop due to safety."""


class MotionStoppedError(RobotError):
    """A move was stopped on request (``request_stop``, the node's ``~/stop``); the arm stands."""


class ReleaseError(RobotError):
    """
    The object did not leave the cup.

    The vacuum still reads sealed after the release (and the blow-off); it hangs on the cup
    until a person takes it off.
    """


class VacuumError(RobotError):
    """The suction cup never reached vacuum, or lost it while holding the object."""
