"""
The controller's safety, robot and runtime states as RTDE reports them.

And how the emulator derives them from the stops in force.

Numbers are those of the RTDE guide and ur_rtde (``getSafetyStatusBits``, ``getSafetyMode``,
``getRobotMode``, ``getRuntimeState``). Pure Python.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    'ROBOT_MODE_NAMES', 'SAFETY_MODE_NAMES', 'STOP_BITS', 'RobotMode', 'RuntimeState', 'SafetyBit',
    'SafetyMode', 'SafetyStops',
]


class SafetyBit:
    """Bits of ``safety_status_bits``."""

    NORMAL = 0
    REDUCED = 1
    PROTECTIVE_STOPPED = 2
    RECOVERY = 3
    SAFEGUARD_STOPPED = 4
    SYSTEM_EMERGENCY_STOPPED = 5
    ROBOT_EMERGENCY_STOPPED = 6
    EMERGENCY_STOPPED = 7
    VIOLATION = 8
    FAULT = 9
    STOPPED_DUE_TO_SAFETY = 10


class SafetyMode:
    """Values of ``safety_mode``."""

    NORMAL = 1
    REDUCED = 2
    PROTECTIVE_STOP = 3
    RECOVERY = 4
    SAFEGUARD_STOP = 5
    SYSTEM_EMERGENCY_STOP = 6
    ROBOT_EMERGENCY_STOP = 7
    VIOLATION = 8
    FAULT = 9


class RobotMode:
    """Values of ``robot_mode``."""

    POWER_OFF = 3
    POWER_ON = 4
    IDLE = 5
    RUNNING = 7


class RuntimeState:
    """Values of ``runtime_state``."""

    STOPPING = 0
    STOPPED = 1
    PLAYING = 2
    PAUSING = 3
    PAUSED = 4
    RESUMING = 5


#: Dashboard names of the safety modes (``safetymode`` / ``safetystatus`` answers).
SAFETY_MODE_NAMES = {
    SafetyMode.NORMAL: 'NORMAL', SafetyMode.REDUCED: 'REDUCED',
    SafetyMode.PROTECTIVE_STOP: 'PROTECTIVE_STOP', SafetyMode.RECOVERY: 'RECOVERY',
    SafetyMode.SAFEGUARD_STOP: 'SAFEGUARD_STOP',
    SafetyMode.SYSTEM_EMERGENCY_STOP: 'SYSTEM_EMERGENCY_STOP',
    SafetyMode.ROBOT_EMERGENCY_STOP: 'ROBOT_EMERGENCY_STOP',
    SafetyMode.VIOLATION: 'VIOLATION', SafetyMode.FAULT: 'FAULT',
}
#: Dashboard names of the robot modes (``robotmode`` answers).
ROBOT_MODE_NAMES = {RobotMode.POWER_OFF: 'POWER_OFF', RobotMode.POWER_ON: 'POWER_ON',
                    RobotMode.IDLE: 'IDLE', RobotMode.RUNNING: 'RUNNING'}

#: ``safety_status_bits`` bit to the mode it implies, most severe first (for set_safety_bits).
_MODE_OF_BIT = (
    (SafetyBit.FAULT, SafetyMode.FAULT), (SafetyBit.VIOLATION, SafetyMode.VIOLATION),
    (SafetyBit.ROBOT_EMERGENCY_STOPPED, SafetyMode.ROBOT_EMERGENCY_STOP),
    (SafetyBit.SYSTEM_EMERGENCY_STOPPED, SafetyMode.SYSTEM_EMERGENCY_STOP),
    (SafetyBit.EMERGENCY_STOPPED, SafetyMode.ROBOT_EMERGENCY_STOP),
    (SafetyBit.PROTECTIVE_STOPPED, SafetyMode.PROTECTIVE_STOP),
    (SafetyBit.SAFEGUARD_STOPPED, SafetyMode.SAFEGUARD_STOP),
    (SafetyBit.RECOVERY, SafetyMode.RECOVERY), (SafetyBit.REDUCED, SafetyMode.REDUCED),
)
#: Bits that mean the arm is held by the safety system.
STOP_BITS = (1 << SafetyBit.PROTECTIVE_STOPPED | 1 << SafetyBit.SAFEGUARD_STOPPED
             | 1 << SafetyBit.SYSTEM_EMERGENCY_STOPPED | 1 << SafetyBit.ROBOT_EMERGENCY_STOPPED
             | 1 << SafetyBit.EMERGENCY_STOPPED | 1 << SafetyBit.VIOLATION | 1 << SafetyBit.FAULT
             | 1 << SafetyBit.STOPPED_DUE_TO_SAFETY)


@dataclass
class SafetyStops:
    """
    The stops in force and the arm's power, from which the reported states follow.

    Attributes
    ----------
    protective : a protective stop (bit 2 alone, as the emulator has always reported it).
    safeguard : the safeguard stop input is open (bits 4 and 10).
    emergency : ``'robot'`` (the pendant's button: bits 6, 7, 10) or ``'system'`` (the
        controller's e-stop input: bits 5, 7, 10), or None.
    powered, brakes_released : the arm's power and brakes (off after an e-stop until
        ``power on`` and ``brake release``).
    bits_override : ``set_safety_bits``: reported as is, the mode derived from it.

    """

    protective: bool = False
    safeguard: bool = False
    emergency: str | None = None
    powered: bool = True
    brakes_released: bool = True
    bits_override: int | None = None

    @property
    def status_bits(self) -> int:
        """``safety_status_bits``."""
        if self.bits_override is not None:
            return self.bits_override
        bits = 0
        if self.emergency is not None:
            bits |= (1 << (SafetyBit.SYSTEM_EMERGENCY_STOPPED if self.emergency == 'system'
                           else SafetyBit.ROBOT_EMERGENCY_STOPPED)
                     | 1 << SafetyBit.EMERGENCY_STOPPED | 1 << SafetyBit.STOPPED_DUE_TO_SAFETY)
        if self.safeguard:
            bits |= 1 << SafetyBit.SAFEGUARD_STOPPED | 1 << SafetyBit.STOPPED_DUE_TO_SAFETY
        if self.protective:
            bits |= 1 << SafetyBit.PROTECTIVE_STOPPED
        return bits or 1 << SafetyBit.NORMAL

    @property
    def mode(self) -> int:
        """``safety_mode``: the most severe stop in force."""
        if self.bits_override is not None:
            for bit, mode in _MODE_OF_BIT:
                if self.bits_override >> bit & 1:
                    return mode
            return SafetyMode.NORMAL
        if self.emergency is not None:
            return (SafetyMode.SYSTEM_EMERGENCY_STOP if self.emergency == 'system'
                    else SafetyMode.ROBOT_EMERGENCY_STOP)
        if self.protective:
            return SafetyMode.PROTECTIVE_STOP
        if self.safeguard:
            return SafetyMode.SAFEGUARD_STOP
        return SafetyMode.NORMAL

    @property
    def robot_mode(self) -> int:
        """``robot_mode``: POWER_OFF, IDLE (powered, brakes on) or RUNNING."""
        if not self.powered:
            return RobotMode.POWER_OFF
        return RobotMode.RUNNING if self.brakes_released else RobotMode.IDLE

    @property
    def holds_arm(self) -> bool:
        """True while a stop keeps the arm from moving (no program can move it)."""
        return bool(self.status_bits & STOP_BITS) or self.robot_mode != RobotMode.RUNNING
