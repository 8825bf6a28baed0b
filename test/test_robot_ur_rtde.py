"""UrRtdeRobot against fake rtde_control / rtde_receive / rtde_io modules (no network)."""

# The fakes mirror ur_rtde's camelCase method names.
# ruff: noqa: N802

from __future__ import annotations

import importlib.util
import logging
import subprocess
import sys
import threading
import time
import types
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from moransac_core.robot import (
    CellSetupError,
    DriverMissingError,
    EmergencyStopError,
    MotionStoppedError,
    PickController,
    ProtectiveStopError,
    RobotConfig,
    RobotConnectionError,
    RobotError,
    RobotSetup,
    RobotTimeoutError,
    SafeguardStopError,
    SafetyError,
    SafetyFaultError,
    UrRtdeRobot,
    VacuumError,
    make_robot,
)
from moransac_core.robot.ur_rtde_robot import watchdog_stop_bound_s

pytestmark = pytest.mark.realtime  # its bounds are wall-clock seconds

ROOT = Path(__file__).resolve().parents[1]
OBSERVE = list(RobotSetup().pick.observe_pose)
DOWN = (np.pi, 0.0, 0.0)


class Rig:
    """Shared state of the fake controller: what was called, and how it misbehaves."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, tuple]] = []
        self.made: list[object] = []
        self.release = threading.Event()  # hung calls wait on this
        self.hang: set[str] = set()       # class or method names that never answer
        self.fail: set[str] = set()       # names that raise RuntimeError
        self.move_result = True
        self.connected = True
        self.safety_bits = 1              # normal mode
        self.input_bits = 0
        self.output_bits = 0
        self.stuck_outputs = False        # outputs acknowledge but never change
        self.analog = [0.0, 0.0]
        self.pose = list(OBSERVE)
        self.arrive = True                # an asynchronous moveL gets there at once
        self.scaling = 1.0                # getSpeedScalingCombined
        self.force = [1.0, -2.0, 3.0, 0.0, 0.0, 0.0]  # getActualTCPForce: a CB3's offset
        self.tcp = list(RobotConfig().tcp_offset)  # the pendant's TCP: the configured one
        self.payload = RobotConfig().payload_kg
        self.kicks = 0
        self.runtime = 2  # getRuntimeState: playing
        self.watchdog_hz = 0.0  # setWatchdog's: a program unkicked for 1 / hz is stopped
        self.last_kick = 0.0
        self.dashboard: str | Exception = 'Stopped'  # the dashboard's answer to 'stop'
        self.dashboard_calls: list[str] = []
        self.outputs_on_stop: int | None = None  # an installation that sets outputs at stop

    def runtime_state(self) -> int:
        """The runtime state, with the program stopped by a starved watchdog."""
        if self.watchdog_hz and time.monotonic() - self.last_kick > 1.0 / self.watchdog_hz:
            self.runtime = 1
        return self.runtime

    def dashboard_command(self, ip: str, command: str, timeout_s: float) -> str:
        self.dashboard_calls.append(command)
        if isinstance(self.dashboard, Exception):
            raise self.dashboard
        if command == 'stop' and self.dashboard.startswith('Stopped'):
            self.runtime = 1
            if self.outputs_on_stop is not None:
                self.output_bits = self.outputs_on_stop
        return self.dashboard

    def enter(self, name: str, *args: object) -> None:
        self.calls.append((name, args))
        if name in self.hang:
            self.release.wait(10)
        if name in self.fail:
            raise RuntimeError(f'{name}: fake failure')

    def names(self) -> list[str]:
        return [name for name, _ in self.calls]


def _modules(rig: Rig) -> dict[str, types.ModuleType]:
    class Base:
        kind = ''

        def __init__(self, *args: object) -> None:
            rig.enter(self.kind, *args)
            self.up = True
            rig.made.append(self)

        def isConnected(self) -> bool:
            return self.up and rig.connected

        def disconnect(self) -> None:
            rig.calls.append((f'{self.kind}.disconnect', ()))
            self.up = False

    class Control(Base):
        kind = 'RTDEControlInterface'
        FLAG_UPLOAD_SCRIPT = 1
        FLAG_USE_EXT_UR_CAP = 2  # ur_rtde 1.6: UPLOAD_SCRIPT 1, USE_EXT_UR_CAP 2, VERBOSE 4

        def __init__(self, *args: object) -> None:
            super().__init__(*args)
            rig.runtime, rig.watchdog_hz = 2, 0.0  # a fresh control script, no watchdog yet

        def moveL(self, pose, speed, accel, asynchronous):
            rig.enter('moveL', pose, speed, accel, asynchronous)
            if rig.arrive:
                rig.pose = list(pose)
            return rig.move_result

        def stopL(self, accel):
            rig.enter('stopL', accel)

        def getTCPOffset(self):
            rig.enter('getTCPOffset')
            return list(rig.tcp)

        def setTcp(self, pose):
            rig.enter('setTcp', list(pose))
            rig.tcp = list(pose)
            return True

        def setPayload(self, mass, cog):
            rig.enter('setPayload', mass, list(cog))
            rig.payload = mass
            return True

        def setWatchdog(self, hz):
            rig.enter('setWatchdog', hz)
            rig.watchdog_hz, rig.last_kick = hz, time.monotonic()
            return True

        def kickWatchdog(self):
            rig.kicks += 1
            rig.last_kick = time.monotonic()
            return True

    class Receive(Base):
        kind = 'RTDEReceiveInterface'

        def getActualTCPPose(self):
            rig.enter('getActualTCPPose')
            return list(rig.pose)

        def getActualDigitalInputBits(self):
            return rig.input_bits

        def getActualDigitalOutputBits(self):
            return rig.output_bits

        def getStandardAnalogInput0(self):
            return rig.analog[0]

        def getStandardAnalogInput1(self):
            return rig.analog[1]

        def getSafetyStatusBits(self):
            return rig.safety_bits

        def getSpeedScalingCombined(self):
            return rig.scaling

        def getActualTCPForce(self):
            return list(rig.force)

        def getPayload(self):
            return rig.payload

        def getRuntimeState(self):
            return rig.runtime_state()

        def isProtectiveStopped(self):
            return bool(rig.safety_bits >> 2 & 1)

    class IO(Base):
        kind = 'RTDEIOInterface'

        def _set(self, bit: int, level: bool) -> bool:
            if not rig.stuck_outputs:
                rig.output_bits = rig.output_bits | 1 << bit if level else \
                    rig.output_bits & ~(1 << bit)
            return True

        def setStandardDigitalOut(self, index, level):
            rig.enter('setStandardDigitalOut', index, level)
            return self._set(index, level)

        def setToolDigitalOut(self, index, level):
            rig.enter('setToolDigitalOut', index, level)
            return self._set(16 + index, level)

    out = {}
    for name, attr, cls in (('rtde_control', 'RTDEControlInterface', Control),
                            ('rtde_receive', 'RTDEReceiveInterface', Receive),
                            ('rtde_io', 'RTDEIOInterface', IO)):
        module = types.ModuleType(name)
        setattr(module, attr, cls)
        out[name] = module
    return out


@pytest.fixture
def rig(monkeypatch: pytest.MonkeyPatch):
    rig = Rig()
    for name, module in _modules(rig).items():
        monkeypatch.setitem(sys.modules, name, module)
    monkeypatch.setattr('moransac_core.robot.ur_rtde_robot.dashboard_command',
                        rig.dashboard_command)
    yield rig
    rig.release.set()  # let hung fake calls finish


def _robot(**driver: object) -> UrRtdeRobot:
    config = RobotConfig(backend='ur_rtde', ip='10.0.0.9', dry_run=False, connect_timeout_s=0.3,
                         io_timeout_s=0.3, retry_delay_s=0.0, connect_retries=0)
    return UrRtdeRobot(replace(config, **driver))


def test_import_does_not_load_ur_rtde() -> None:
    code = ('import sys, moransac_core.robot; '
            "print(sorted(m for m in sys.modules if m.startswith('rtde')))")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout.strip()
    assert out == '[]'


def test_missing_ur_rtde_says_how_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, 'rtde_control', None)
    with pytest.raises(DriverMissingError, match='pip install ur_rtde'):
        _robot().connect()


def test_connect_opens_all_three_and_close_disconnects(rig: Rig) -> None:
    robot = _robot()
    robot.connect()
    assert robot.is_connected and robot.is_live
    assert rig.calls[:3] == [('RTDEReceiveInterface', ('10.0.0.9', 125.0)),
                             ('RTDEControlInterface', ('10.0.0.9', 125.0)),
                             ('RTDEIOInterface', ('10.0.0.9',))]
    # Then the cell check (the TCP; the payload is read from the receive stream) and the
    # watchdog.
    assert rig.names()[3:5] == ['getTCPOffset', 'setWatchdog']
    robot.close()
    assert sorted(rig.names()[5:]) == ['RTDEControlInterface.disconnect',
                                       'RTDEIOInterface.disconnect',
                                       'RTDEReceiveInterface.disconnect']
    assert not robot.is_connected and not robot.is_live


def test_an_io_link_switches_outputs_without_taking_the_arm(rig: Rig) -> None:
    # A release after an abort: constructing the control interface uploads the control
    # script, which stops any program on the pendant and takes the arm.
    robot = _robot()
    robot.connect_io()
    assert [name for name, _ in rig.calls] == ['RTDEReceiveInterface', 'RTDEIOInterface']
    assert robot.is_connected and not robot.is_motion_ready and not robot.is_live
    robot.suction(False)  # confirmed on the output bits, over the IO interface
    robot.stop()  # no program of this driver runs: nothing to stop, nothing sent
    with pytest.raises(RobotConnectionError, match='call connect'):
        robot.move_linear([0.45, 0.0, 0.2, *DOWN], 0.1, 0.5)
    assert 'RTDEControlInterface' not in rig.names() and rig.kicks == 0
    robot.connect()  # motion: opened again in full
    assert robot.is_motion_ready and rig.names().count('RTDEControlInterface') == 1
    robot.connect_io()  # connected already: left as it is
    assert rig.names().count('RTDEReceiveInterface') == 2
    robot.close()


def test_external_control_urcap_flags(rig: Rig) -> None:
    _robot(use_external_control_urcap=True, ur_cap_port=50010).connect()
    assert ('RTDEControlInterface', ('10.0.0.9', 125.0, 2, 50010)) in rig.calls
    # The fake's flag is the real binding's (it once said 4, ur_rtde's FLAG_VERBOSE); the
    # real module is asked in a fresh interpreter, this one has the fake.
    real = subprocess.run([sys.executable, '-c', 'import rtde_control as r; print(int('
                           'r.RTDEControlInterface.FLAG_USE_EXT_UR_CAP))'],
                          capture_output=True, text=True, timeout=60)
    if real.returncode == 0:
        assert real.stdout.strip() == '2'



def test_registers_taken_by_another_client_are_one_clear_error(rig: Rig) -> None:
    from moransac_core.robot import RegistersInUseError

    def taken(*args: object) -> None:
        raise RuntimeError('RTDEIOInterface: One of the RTDE input registers are already in '
                           'use! Currently you must disable the EtherNet/IP adapter, PROFINET '
                           'or any MODBUS unit configured on the robot.')

    robot = _robot(connect_retries=2)
    modules = sys.modules['rtde_io']
    original = modules.RTDEIOInterface
    modules.RTDEIOInterface = taken
    try:
        with pytest.raises(RegistersInUseError, match='taken by another client') as caught:
            robot.connect()
    finally:
        modules.RTDEIOInterface = original
    assert 'UR ROS driver' in str(caught.value) and '\n' not in str(caught.value)
    assert rig.names().count('RTDEReceiveInterface') == 1  # not retried: it cannot help
    assert not robot.is_connected


def test_hanging_constructor_times_out_within_the_bound(rig: Rig) -> None:
    rig.hang.add('RTDEReceiveInterface')
    robot = _robot(connect_retries=1)
    start = time.monotonic()
    with pytest.raises(RobotTimeoutError) as caught:
        robot.connect()
    elapsed = time.monotonic() - start
    assert elapsed < 2 * 0.3 + 0.5, elapsed
    assert 'after 2 attempt(s)' in str(caught.value) and 'within 0.3 s' in str(caught.value)
    assert rig.names().count('RTDEReceiveInterface') == 2
    rig.hang.clear()
    rig.release.set()  # the listener answers late: the late interface is disconnected
    deadline = time.monotonic() + 2
    while rig.names().count('RTDEReceiveInterface.disconnect') < 2 and \
            time.monotonic() < deadline:
        time.sleep(0.01)
    assert rig.names().count('RTDEReceiveInterface.disconnect') == 2
    robot.connect()  # and a later connect works
    assert robot.is_connected


def test_failing_constructor_is_a_connection_error_after_retries(rig: Rig) -> None:
    rig.fail.add('RTDEControlInterface')
    with pytest.raises(RobotConnectionError, match='after 3 attempt') as caught:
        _robot(connect_retries=2).connect()
    assert not isinstance(caught.value, RobotTimeoutError)
    assert 'RTDEControlInterface(10.0.0.9): RTDEControlInterface: fake failure' in \
        str(caught.value)
    assert rig.names().count('RTDEControlInterface') == 3


def test_move_sends_movel_asynchronously_and_waits_for_the_arm(rig: Rig) -> None:
    robot = _robot()
    robot.connect()
    target = [0.45, 0.1, 0.2, *DOWN]
    robot.move_linear(target, 0.1, 0.5)
    # Asynchronous, so that a stopL can reach the arm during the move; done at the target.
    assert ('moveL', (target, 0.1, 0.5, True)) in rig.calls
    np.testing.assert_allclose(robot.tcp_pose(), target)
    assert 'stopL' not in rig.names()


def _overrun(rig: Rig, scaling: float, **changes: object) -> tuple[float, BaseException]:
    """A move the arm never finishes, at ``scaling``; the seconds to its error, the error."""
    robot = _robot(move_timeout_margin_s=0.2, **changes)
    robot.connect()
    rig.arrive, rig.scaling = False, scaling
    start = time.monotonic()
    with pytest.raises(RobotTimeoutError, match='not at the target') as caught:
        robot.move_linear([0.40, 0.0, 0.34, *DOWN], 0.1, 0.5)  # 0.3 s estimated
    elapsed = time.monotonic() - start
    # Stopped over the healthy link (it used to be marked broken, so no stopL was sent).
    assert rig.names()[-1] == 'stopL' and robot.is_connected
    assert 'the arm was stopped' in str(caught.value)
    return elapsed, caught.value


def test_a_move_past_its_bound_is_stopped_and_the_link_kept(rig: Rig) -> None:
    elapsed, _ = _overrun(rig, 1.0)
    assert 0.4 < elapsed < 1.5  # 0.3 s estimated + 0.2 s margin


def test_the_speed_slider_stretches_the_bound(rig: Rig) -> None:
    full, _ = _overrun(rig, 1.0)
    rig.calls.clear()
    quarter, error = _overrun(rig, 0.25)
    # The move time (0.3 + 0.2 s) at a quarter of the speed: 2 s, not 0.5 s.
    assert quarter > 3.0 * full and quarter < 4.0
    assert 'speed scaling now 0.25' in str(error)


def test_a_slider_at_zero_holds_a_move_only_so_long(rig: Rig) -> None:
    elapsed, _ = _overrun(rig, 0.0, min_speed_scaling=0.5)
    assert 0.8 < elapsed < 2.0  # (0.3 + 0.2) s / 0.5


def test_a_requested_stop_stops_the_move_at_once(rig: Rig) -> None:
    robot = _robot(move_timeout_margin_s=30.0)
    robot.connect()
    rig.arrive = False
    timer = threading.Timer(0.3, robot.request_stop)
    timer.start()
    start = time.monotonic()
    with pytest.raises(MotionStoppedError, match='stopped on request'):
        robot.move_linear([0.40, 0.0, 0.34, *DOWN], 0.1, 0.5)
    assert time.monotonic() - start < 1.5
    assert rig.names()[-1] == 'stopL' and robot.is_connected
    rig.arrive = True
    # Until the stop is cleared no move is sent (a stop between two moves of a pick holds).
    with pytest.raises(MotionStoppedError, match='not sent, a stop was requested'):
        robot.move_linear([0.40, 0.0, 0.34, *DOWN], 0.1, 0.5)
    assert rig.names().count('moveL') == 1
    robot.clear_stop()
    robot.move_linear([0.40, 0.0, 0.34, *DOWN], 0.1, 0.5)  # the next move runs again


@pytest.mark.parametrize('bit, kind, words', [
    (2, ProtectiveStopError, 'protective stop'),
    (3, SafetyFaultError, 'recovery mode'),
    (4, SafeguardStopError, 'safeguard stop'),
    (5, EmergencyStopError, 'system emergency stop'),
    (6, EmergencyStopError, 'robot emergency stop'),
    (7, EmergencyStopError, 'emergency stopped'),
    (8, SafetyFaultError, 'violation'),
    (9, SafetyFaultError, 'fault'),
    (10, SafetyFaultError, 'stopped due to safety'),
])
def test_every_stopping_safety_bit_is_its_typed_error(rig: Rig, bit: int, kind: type,
                                                      words: str) -> None:
    robot = _robot(move_timeout_margin_s=30.0)
    robot.connect()
    rig.safety_bits = 1 | 1 << bit
    with pytest.raises(kind, match=words):
        robot.move_linear([0.45, 0.0, 0.2, *DOWN], 0.1, 0.5)
    assert 'moveL' not in rig.names() and robot.protective_stopped()
    # And during a move: the watcher reads the status every poll.
    rig.safety_bits, rig.arrive = 1, False
    threading.Timer(0.2, lambda: setattr(rig, 'safety_bits', 1 | 1 << bit)).start()
    with pytest.raises(kind, match=words):
        robot.move_linear([0.45, 0.0, 0.2, *DOWN], 0.1, 0.5)
    assert issubclass(kind, ProtectiveStopError)


def test_a_seal_lost_during_a_held_move_stops_the_arm(rig: Rig) -> None:
    robot = _robot(move_timeout_margin_s=30.0)
    robot.connect()
    rig.input_bits = 1  # vacuum (digital input 0, active high)
    robot.watch_vacuum(True)
    rig.arrive = False
    threading.Timer(0.2, lambda: setattr(rig, 'input_bits', 0)).start()
    with pytest.raises(VacuumError, match='vacuum lost during the move; the arm was stopped'):
        robot.move_linear([0.45, 0.0, 0.2, *DOWN], 0.1, 0.5)
    assert rig.names()[-1] == 'stopL' and robot.is_connected
    robot.watch_vacuum(False)  # released: moves no longer look at the sensor
    rig.arrive = True
    robot.move_linear([0.45, 0.0, 0.2, *DOWN], 0.1, 0.5)


def test_connect_refuses_a_tcp_left_at_the_flange(rig: Rig) -> None:
    rig.tcp = [0.0] * 6
    with pytest.raises(CellSetupError, match=r'the flange: no TCP set.*robot\.tcp_offset'):
        _robot().connect()
    assert 'moveL' not in rig.names() and 'setTcp' not in rig.names()
    assert all(not i.up for i in rig.made)  # everything it opened was closed again
    assert rig.names().count('RTDEReceiveInterface') == 1  # a set-up error is not retried
    # Within the tolerance it connects; a rotated TCP is refused as well.
    rig.tcp = [0.0, 0.0005, 0.15, 0.0, 0.0, 0.0]
    _robot(connect_retries=0).connect()
    rig.tcp = [0.0, 0.0, 0.15, 0.0, 0.0, 0.05]  # 3 degrees about z
    with pytest.raises(CellSetupError, match='deg apart'):
        _robot().connect()


def test_connect_refuses_a_wrong_payload_or_sets_the_cell_when_asked(rig: Rig) -> None:
    rig.payload = 2.0
    with pytest.raises(CellSetupError, match=r'payload of 2\.000 kg'):
        _robot().connect()
    rig.tcp = [0.0] * 6
    robot = _robot(cell_check='set', tcp_offset=(0.0, 0.0, 0.18, 0.0, 0.0, 0.0),
                   payload_kg=0.7)
    before = len(rig.calls)
    robot.connect()
    assert rig.tcp == [0.0, 0.0, 0.18, 0.0, 0.0, 0.0] and rig.payload == 0.7
    names = rig.names()[before:]
    assert names.index('setTcp') < names.index('getTCPOffset')  # sent, then read back
    rig.tcp = [0.0] * 6
    _robot(cell_check='off').connect()  # trusting the pendant


def test_a_payload_the_controller_does_not_report_is_said_to_be_unchecked(
        rig: Rig, caplog: pytest.LogCaptureFixture) -> None:
    rig.payload = float('nan')  # an older CB3's RTDE: no payload in the output recipe
    with caplog.at_level(logging.WARNING, logger='moransac_core.robot.ur_rtde_robot'):
        _robot().connect()
    assert 'does not report its payload' in caplog.text and 'is not checked' in caplog.text


def test_the_watchdog_is_set_and_kicked_until_close(rig: Rig) -> None:
    robot = _robot(watchdog_hz=5.0)
    robot.connect()
    assert ('setWatchdog', (5.0,)) in rig.calls
    time.sleep(0.5)
    assert rig.kicks >= 0.5 * 50 * 0.5  # 50 Hz asked; half of it on a loaded machine
    robot.close()
    kicks = rig.kicks
    time.sleep(0.2)
    assert rig.kicks == kicks  # no kick after close
    _robot(watchdog_hz=0.0).connect()
    assert rig.names().count('setWatchdog') == 1


def test_a_control_script_that_stops_mid_move_ends_the_move_at_once(rig: Rig) -> None:
    robot = _robot(move_timeout_margin_s=30.0)
    robot.connect()
    rig.arrive = False
    threading.Timer(0.2, lambda: setattr(rig, 'runtime', 1)).start()  # the watchdog fired
    start = time.monotonic()
    with pytest.raises(RobotError, match='control script stopped during the move'):
        robot.move_linear([0.45, 0.0, 0.2, *DOWN], 0.1, 0.5)
    assert time.monotonic() - start < 2.0  # not the 30 s bound


def test_a_vacuum_contact_stops_the_approach_at_the_seal(rig: Rig) -> None:
    robot = _robot(move_timeout_margin_s=30.0)
    robot.connect()
    rig.arrive = False  # still descending when the cup seals
    threading.Timer(0.2, lambda: setattr(rig, 'input_bits', 1)).start()
    assert robot.move_until_contact([0.45, 0.0, 0.04, *DOWN], 0.03, 0.5, 'vacuum')
    assert rig.names()[-1] == 'stopL' and robot.is_connected
    # Reaching the waypoint without a seal is no contact (the pick then waits for vacuum).
    rig.input_bits, rig.arrive = 0, True  # (fast: the watcher waits out the move's profile)
    assert not robot.move_until_contact([0.45, 0.0, 0.04, *DOWN], 0.25, 1.2, 'vacuum')


def test_a_seal_before_the_approach_is_refused_before_moving(rig: Rig) -> None:
    robot = _robot()
    robot.connect()
    rig.input_bits = 1
    with pytest.raises(VacuumError, match='before the approach touched anything'):
        robot.move_until_contact([0.45, 0.0, 0.04, *DOWN], 0.03, 0.5, 'vacuum')
    assert 'moveL' not in rig.names()


def test_a_force_contact_stops_at_the_change_not_at_the_offset(rig: Rig) -> None:
    robot = _robot(move_timeout_margin_s=30.0)
    robot.connect()
    rig.arrive = False
    # The reading starts at a 3.7 N offset (tared); 10 N more is under the 15 N threshold, 20
    # N more is a contact.
    threading.Timer(0.1, lambda: setattr(rig, 'force', [1.0, -2.0, 13.0, 0, 0, 0])).start()
    threading.Timer(0.4, lambda: setattr(rig, 'force', [1.0, -2.0, 23.0, 0, 0, 0])).start()
    start = time.monotonic()
    assert robot.move_until_contact([0.45, 0.0, 0.04, *DOWN], 0.03, 0.5, 'force', 15.0)
    assert time.monotonic() - start >= 0.35 and rig.names()[-1] == 'stopL'


def test_a_tool_straight_down_arrives_whichever_sign_its_rotation_vector_reads(
        rig: Rig) -> None:
    # [pi, 0, 0] and [-pi, 0, 0] are one orientation; a controller may report either.
    from moransac_core.robot.ur_rtde_robot import rotation_angle

    assert rotation_angle(np.array([0, 0, 0, np.pi, 0, 0]),
                          np.array([0, 0, 0, -np.pi, 0, 0])) < 1e-9
    robot = _robot(move_timeout_margin_s=0.5)
    robot.connect()
    rig.arrive = False
    rig.pose = [0.45, 0.1, 0.2, -np.pi, 0.0, 0.0]  # the target, its rotation read the other way
    # Bounded as a 2 pi turn (the rotation vectors' difference): at the caps, about 6.5 s.
    robot.move_linear([0.45, 0.1, 0.2, *DOWN], 0.25, 1.2)
    assert 'stopL' not in rig.names()


def test_reduced_mode_is_no_stop(rig: Rig) -> None:
    robot = _robot()
    robot.connect()
    rig.safety_bits = 1 | 1 << 1  # normal + reduced: the arm moves, slower
    robot.move_linear([0.45, 0.0, 0.2, *DOWN], 0.1, 0.5)
    assert not robot.protective_stopped()


@pytest.mark.parametrize('pose, speed, accel, message', [
    ([0.9, 0.0, 0.2, *DOWN], 0.1, 0.5, 'x = 0.9000 m'),
    ([0.45, 0.0, 0.001, *DOWN], 0.1, 0.5, 'below the lowest allowed height'),
    ([0.45, 0.0, 0.2, *DOWN], 0.3, 0.5, 'speed 0.3 m/s is 0.05 m/s over the cap'),
    ([0.45, 0.0, 0.2, *DOWN], 0.1, 1.5, 'acceleration 1.5'),
    ([0.65, 0.4, 0.4, *DOWN], 0.1, 0.5, "out of the UR5's reach"),  # the box's far top corner
])
def test_refused_moves_send_nothing(rig: Rig, pose, speed, accel, message: str) -> None:
    robot = _robot()
    robot.connect()
    with pytest.raises(SafetyError, match=message):
        robot.move_linear(pose, speed, accel)
    assert 'moveL' not in rig.names() and 'getActualTCPPose' not in rig.names()


def test_protective_stop_before_and_during_a_move(rig: Rig) -> None:
    robot = _robot()
    robot.connect()
    rig.safety_bits = 1 | 1 << 2
    with pytest.raises(ProtectiveStopError, match='protective stop; clear it'):
        robot.move_linear([0.45, 0.0, 0.2, *DOWN], 0.1, 0.5)
    assert 'moveL' not in rig.names()
    rig.safety_bits, rig.move_result = 1, False

    def stop_during_move(pose, speed, accel, asynchronous):
        rig.safety_bits = 1 | 1 << 2
        return False

    rig.made[1].moveL = stop_during_move
    with pytest.raises(ProtectiveStopError):
        robot.move_linear([0.45, 0.0, 0.2, *DOWN], 0.1, 0.5)
    rig.safety_bits = 1 | 1 << 7
    with pytest.raises(EmergencyStopError, match='emergency stopped'):
        robot.move_linear([0.45, 0.0, 0.2, *DOWN], 0.1, 0.5)


def test_lost_link_during_a_move_and_reconnect(rig: Rig) -> None:
    robot = _robot()
    robot.connect()
    rig.move_result, rig.connected = False, False
    with pytest.raises(RobotConnectionError, match=r'connection to 10\.0\.0\.9 was lost'):
        robot.move_linear([0.45, 0.0, 0.2, *DOWN], 0.1, 0.5)
    rig.move_result, rig.connected = True, True
    with pytest.raises(RobotConnectionError, match='broken; reconnect'):
        robot.suction(False)
    robot.reconnect()
    robot.suction(False)
    assert rig.calls[-1] == ('setStandardDigitalOut', (0, False))


def test_controller_refusal_is_a_robot_error(rig: Rig) -> None:
    robot = _robot()
    robot.connect()
    rig.move_result = False
    with pytest.raises(RobotError, match='moveL failed') as caught:
        robot.move_linear([0.45, 0.0, 0.2, *DOWN], 0.1, 0.5)
    assert type(caught.value) is RobotError


def test_silent_server_during_a_move_times_out(rig: Rig) -> None:
    robot = _robot(move_timeout_margin_s=0.2)
    robot.connect()
    rig.hang.add('moveL')
    start = time.monotonic()
    with pytest.raises(RobotTimeoutError, match='moveL: no answer'):
        robot.move_linear([0.40, 0.0, 0.34, *DOWN], 0.1, 0.5)  # ~0.3 s estimated
    assert time.monotonic() - start < 1.5
    assert not robot.is_connected
    rig.hang.clear()
    rig.release.set()
    robot.reconnect()
    assert robot.is_connected


@pytest.mark.parametrize('driver, call', [
    ({}, ('setStandardDigitalOut', (0, True))),
    ({'suction_output_index': 3, 'suction_active_high': False},
     ('setStandardDigitalOut', (3, False))),
    ({'suction_output': 'tool', 'suction_output_index': 1}, ('setToolDigitalOut', (1, True))),
])
def test_suction_output_wiring(rig: Rig, driver: dict, call: tuple) -> None:
    robot = _robot(**driver)
    robot.connect()
    robot.suction(True)
    assert rig.calls[-1] == call


@pytest.mark.parametrize('driver, bit', [({}, 0), ({'suction_output': 'tool',
                                                   'suction_output_index': 1}, 17)])
def test_release_is_confirmed_on_the_output_bits(rig: Rig, driver: dict, bit: int) -> None:
    robot = _robot(**driver)
    robot.connect()
    robot.suction(True)
    assert rig.output_bits >> bit & 1
    robot.suction(False)
    assert not rig.output_bits >> bit & 1
    robot.suction(True)
    rig.stuck_outputs = True  # acknowledged, never applied: say so, after one more try
    with pytest.raises(RobotError, match='still reads high after two tries; suction may '
                       'still be on'):
        robot.suction(False)
    assert [name for name, _ in rig.calls[-2:]] == [rig.calls[-1][0]] * 2


def test_vacuum_input_wiring(rig: Rig) -> None:
    robot = _robot(vacuum_input_index=17)
    robot.connect()
    assert not robot.vacuum_ok()
    rig.input_bits = 1 << 17
    assert robot.vacuum_ok()
    robot = _robot(vacuum_input_index=17, vacuum_active_high=False)
    robot.connect()
    assert not robot.vacuum_ok()
    robot = _robot(vacuum_input='analog', vacuum_input_index=1, vacuum_threshold=4.0)
    robot.connect()
    rig.analog = [9.0, 3.9]
    assert not robot.vacuum_ok()
    rig.analog = [0.0, 4.0]
    assert robot.vacuum_ok()
    robot = _robot(vacuum_input='analog', vacuum_threshold=1.0, vacuum_active_high=False)
    robot.connect()
    assert robot.vacuum_ok()  # 0 V: a pressure switch that drops when sealed


def test_stop_sends_stopl(rig: Rig) -> None:
    robot = _robot(stop_accel_m_s2=3.0)
    robot.connect()
    robot.stop()
    assert rig.calls[-1] == ('stopL', (3.0,))


SAFEGUARD = 1 | 1 << 4  # normal mode and a safeguard stop


def test_a_safety_stop_ends_the_program_through_the_dashboard(rig: Rig) -> None:
    # A safeguard stop only pauses the program: the paused script reads no stopL, and the
    # interrupted move resumes when the safeguard closes unless the program is ended.
    robot = _robot()
    robot.connect()
    rig.safety_bits = SAFEGUARD
    robot.stop()
    assert rig.dashboard_calls == ['stop'] and 'stopL' not in rig.names()
    assert rig.runtime == 1
    kicks = rig.kicks
    time.sleep(0.25)
    assert rig.kicks == kicks  # the watchdog is left to starve as well
    rig.safety_bits = 1
    with pytest.raises(RobotConnectionError, match='reconnect'):
        robot.move_linear([0.45, 0.0, 0.2, *DOWN], 0.1, 0.5)
    assert 'moveL' not in rig.names()


@pytest.mark.parametrize('answer', [
    'Command is not allowed due to the robot being in local control',  # e-Series, Local mode
    RobotTimeoutError('dashboard at 10.0.0.9: no answer within 0.3 s'),
])
def test_without_the_dashboard_the_starved_watchdog_ends_the_program(
        rig: Rig, answer: str | Exception) -> None:
    robot = _robot(watchdog_hz=5.0, move_timeout_margin_s=30.0)
    robot.connect()
    rig.dashboard, rig.arrive = answer, False
    threading.Timer(0.2, lambda: setattr(rig, 'safety_bits', SAFEGUARD)).start()
    start = time.monotonic()
    with pytest.raises(SafeguardStopError) as stopped:
        robot.move_linear([0.45, 0.0, 0.2, *DOWN], 0.1, 0.5)
    elapsed = time.monotonic() - start
    assert 'could not be ended' not in str(stopped.value), stopped.value
    assert rig.runtime == 1 and rig.dashboard_calls == ['stop']
    # The program ends one watchdog period (0.2 s) after the last kick; the stop waits for no
    # more than the bound (two periods and 0.5 s) on top of the move's 0.2 s.
    assert elapsed < 0.2 + watchdog_stop_bound_s(robot.config) + 0.3, elapsed


@pytest.mark.parametrize('installation_clears_it', [False, True])
def test_the_suction_output_is_read_back_after_the_program_stop(
        rig: Rig, installation_clears_it: bool) -> None:
    # The hold rule needs the ejector's output kept when the program ends; an installation
    # can set an output on program stop, which the driver must report.
    robot = _robot(move_timeout_margin_s=30.0)
    robot.connect()
    robot.suction(True)
    assert rig.output_bits & 1
    rig.outputs_on_stop = 0 if installation_clears_it else None
    rig.arrive = False
    threading.Timer(0.2, lambda: setattr(rig, 'safety_bits', SAFEGUARD)).start()
    with pytest.raises(SafeguardStopError) as stopped:
        robot.move_linear([0.45, 0.0, 0.2, *DOWN], 0.1, 0.5)
    message = str(stopped.value)
    assert ('the suction output reads OFF after the program stop' in message) == (
        installation_clears_it), message
    assert rig.dashboard_calls == ['stop']


def test_a_program_nothing_ends_is_said_to_need_the_pendant(rig: Rig) -> None:
    robot = _robot(watchdog_hz=0.0)
    robot.connect()
    rig.dashboard, rig.safety_bits = 'Command is not allowed', SAFEGUARD
    with pytest.raises(RobotError, match=r'watchdog_hz is 0.*end the program on the pendant'):
        robot.stop()
    robot = _robot(watchdog_hz=5.0)
    robot.connect()
    rig.watchdog_hz = 0.0  # a controller that does not act on the starved watchdog
    start = time.monotonic()
    with pytest.raises(RobotError, match=r'still runs.*end the program on the pendant'):
        robot.stop()
    assert time.monotonic() - start >= watchdog_stop_bound_s(robot.config)


def test_dry_run_opens_receive_only_and_sends_nothing(rig: Rig) -> None:
    robot = _robot(dry_run=True)
    robot.connect()
    assert robot.is_connected and not robot.is_live
    assert [type(i).__name__ for i in rig.made] == ['Receive']
    robot.move_linear([0.45, 0.0, 0.2, *DOWN], 0.1, 0.5)
    robot.suction(True)
    robot.stop()
    with pytest.raises(SafetyError):  # still checked
        robot.move_linear([0.9, 0.0, 0.2, *DOWN], 0.1, 0.5)
    np.testing.assert_allclose(robot.tcp_pose(), OBSERVE)  # reading is fine
    assert not any(n in rig.names() for n in ('moveL', 'stopL', 'setStandardDigitalOut'))
    assert [name for name, _ in robot.dry_run_log] == ['move_linear', 'suction', 'stop']


def test_dry_run_pick_against_ur_rtde_never_moves(rig: Rig) -> None:
    rig.input_bits = 1  # the vacuum sensor reads sealed
    setup = RobotSetup(driver=RobotConfig(backend='ur_rtde', connect_timeout_s=0.3))
    robot = make_robot(setup)
    assert isinstance(robot, UrRtdeRobot) and robot.dry_run
    robot.connect()
    point_cam, approach_cam = [0.0, 0.075, 0.30], [0.0, 0.0, 1.0]  # 15 cm above the table
    # Even a controller told to run sends nothing through a dry-run robot.
    outcome = PickController(robot, setup, dry_run=False).pick(point_cam, approach_cam, OBSERVE)
    assert outcome.ok
    assert [name for name, _ in robot.dry_run_log] == [  # a vacuum contact: suction first
        'move_linear', 'suction', 'move_linear', 'move_linear', 'move_linear', 'suction',
        'move_linear']
    assert not any(n in rig.names() for n in ('RTDEControlInterface', 'RTDEIOInterface',
                                              'moveL', 'setStandardDigitalOut'))


def test_live_pick_refused_with_the_placeholder_hand_eye(rig: Rig) -> None:
    setup = RobotSetup(driver=RobotConfig(backend='ur_rtde', dry_run=False,
                                          connect_timeout_s=0.3))
    robot = make_robot(setup)
    robot.connect()
    outcome = PickController(robot, setup).pick([0.0, 0.075, 0.30], [0, 0, 1.0], OBSERVE)
    assert not outcome.ok and 'hand_eye.calibrated is false' in outcome.reason
    assert 'moveL' not in rig.names() and 'setStandardDigitalOut' not in rig.names()


def test_hardware_script_without_motion_only_reads(rig: Rig,
                                                   capsys: pytest.CaptureFixture) -> None:
    spec = importlib.util.spec_from_file_location('ur5_hardware_check',
                                                  ROOT / 'scripts' / 'ur5_hardware_check.py')
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    assert script.main(['--ip', '10.0.0.9', '--config', str(ROOT / 'config' / 'robot.yaml')]) \
        == 0
    out = capsys.readouterr().out
    assert 'TCP pose' in out and 'vacuum' in out and 'motion not enabled' in out
    assert [type(i).__name__ for i in rig.made] == ['Receive']


def test_the_cell_check_accepts_the_payload_of_a_part_still_held(
        rig: Rig, caplog: pytest.LogCaptureFixture) -> None:
    rig.payload = RobotConfig().payload_kg + 1.2  # an abort left a 1.2 kg part on the cup
    with pytest.raises(CellSetupError, match=r'payload of 1\.700 kg'):
        _robot().connect()  # nothing is said to be carried: a wrong payload
    with caplog.at_level(logging.WARNING, logger='moransac_core.robot.ur_rtde_robot'):
        _robot(object_mass_kg=1.2).connect()
    assert 'counts a held object' in caplog.text
    rig.payload = RobotConfig().payload_kg + 0.6  # neither the tool nor tool and part
    with pytest.raises(CellSetupError):
        _robot(object_mass_kg=1.2).connect()
