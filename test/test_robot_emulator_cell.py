"""
The loopback UR emulator's cell features through the real ur_rtde client: a stop that brakes
along the path, the safeguard and emergency stops, a stall after the port probe, the TCP offset
and payload, the RTDE watchdog, contact and the contact force.

The assertions are the physics' (a stop from speed ``v`` at ``a`` rests ``v**2 / (2 a)``
further on, within a tick's travel; the watchdog stops the program within ``1 / f`` and two
ticks), not values of one run. The emulator runs in a child process (ur_rtde's constructors
hold the GIL), one at a time under the port lock: a CB3 first, then an e-Series controller for
what ur_rtde's script does only there.
"""

from __future__ import annotations

import math
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import asdict
from typing import Any

import pytest
from test_robot_emulator import bounded, construct, disconnect, wait

from moransac_core.robot.errors import RobotTimeoutError
from moransac_core.robot.ur_rtde_robot import probe_controller
from moransac_core.testing.ur_emulator.dashboard import LOCAL_MODE_REFUSAL
from moransac_core.testing.ur_emulator.model import LinearMove, VacuumModel
from moransac_core.testing.ur_emulator.process import EmulatorProcess, port_lock
from moransac_core.testing.ur_emulator.server import EmulatorConfig, EmulatorPortError

__all__: list[str] = []

pytest.importorskip('rtde_control')
pytestmark = [pytest.mark.realtime, pytest.mark.timeout(120)]

HOST = '127.0.0.1'
DOWN = [math.pi, 0.0, 0.0]
START = [0.4, 0.0, 0.35, *DOWN]
SURFACE_Z = 0.05
TIME_SCALE = 2.0
TICK_HZ = 250.0
#: Emulator seconds per tick (the tick runs at TICK_HZ wall).
TICK_S = TIME_SCALE / TICK_HZ
SAFETY_DECEL = 2.0
STIFFNESS = 2000.0

# A CB3 whose TCP is the flange, with no payload, and whose watchdog counts emulator seconds.
CB3 = EmulatorConfig(time_scale=TIME_SCALE, tick_hz=TICK_HZ,
                     vacuum=VacuumModel(contact_z_m=SURFACE_Z),
                     safety_stop_decel_m_s2=SAFETY_DECEL, contact_stiffness_n_m=STIFFNESS,
                     tcp_offset=(0.0,) * 6, payload_kg=0.0, payload_cog_m=(0.0,) * 3,
                     watchdog_clock='emulator')
E_SERIES = EmulatorConfig(time_scale=TIME_SCALE, tick_hz=TICK_HZ,
                          vacuum=VacuumModel(contact_z_m=SURFACE_Z),
                          controller_version=(5, 11, 1, 108318),
                          polyscope_version='URSoftware 5.11.1.108318 (Dec 06 2021)',
                          safety_stop_decel_m_s2=SAFETY_DECEL, safeguard_reset='manual',
                          contact_stiffness_n_m=STIFFNESS, watchdog_clock='wall')


class Cell:
    """One emulator process at a time, restarted when a test wants another controller."""

    def __init__(self) -> None:
        self.process: EmulatorProcess | None = None
        self.config: EmulatorConfig | None = None

    def get(self, config: EmulatorConfig) -> EmulatorProcess:
        if self.process is None or self.config is not config:
            self.close()
            process = EmulatorProcess(config)
            try:
                process.start()
            except EmulatorPortError as error:
                pytest.skip(f'a UR port is taken: {error}')
            self.process, self.config = process, config
        self.process.call('reset')
        return self.process

    def close(self) -> None:
        if self.process is not None:
            self.process.stop()
        self.process = self.config = None


@pytest.fixture(scope='module')
def cell() -> Iterator[Cell]:
    with port_lock(60.0) as locked:
        if not locked:
            pytest.skip('another UR emulator held the port lock for 60 s')
        cells = Cell()
        try:
            yield cells
        finally:
            cells.close()


@pytest.fixture
def cb3(cell: Cell) -> EmulatorProcess:
    return cell.get(CB3)


@pytest.fixture
def e_series(cell: Cell) -> EmulatorProcess:
    return cell.get(E_SERIES)


def _last(em: EmulatorProcess, name: str) -> tuple[Any, float]:
    """Arguments and emulator time of the last command ``name`` the script model ran."""
    for command, args, t in reversed(em.get('commands')):
        if command == name:
            return args, t
    raise AssertionError(f'no {name} in {em.get("commands")}')


def _pose_at(em: EmulatorProcess, t: float) -> list[float]:
    """Where the test's first movel (from the start pose, full slider) put the TCP at
    emulator time ``t``: the profile the emulator's model follows."""
    for command, args, t0 in em.get('commands'):
        if command == 'movel':
            target, speed, accel, _ = args
            return LinearMove(list(START), list(target), speed, accel, t0).pose(t)
    raise AssertionError('no movel')


def _cruising(em: EmulatorProcess, ramp_s: float, timeout_s: float = 5.0) -> None:
    """
    Wait until the last movel has run ``ramp_s`` emulator seconds and a margin (it reaches
    the controller some ticks after moveL returns, more on a loaded machine).
    """
    def past_ramp() -> bool:
        moves = [t for command, _, t in em.get('commands') if command == 'movel']
        return bool(moves) and em.call('now') - moves[-1] >= ramp_s + 10 * TICK_S

    assert wait(past_ramp, timeout_s), 'the move did not start'


def _rest(em: EmulatorProcess, timeout_s: float = 5.0) -> list[float]:
    assert wait(lambda: not em.get('moving'), timeout_s), 'the arm did not come to rest'
    return em.get('tcp_pose')


def _dashboard(command: str) -> str:
    with socket.create_connection((HOST, 29999), timeout=2.0) as conn:
        conn.settimeout(2.0)
        reader = conn.makefile('rb')
        reader.readline()  # greeting
        conn.sendall(command.encode() + b'\n')
        return reader.readline().decode().strip()


FAR = [0.4, 0.3, 0.35, *DOWN]


# -- deceleration ------------------------------------------------------------------------


@pytest.mark.parametrize('decel', [1.0, 4.0])
def test_stopl_brakes_along_the_path(cb3: EmulatorProcess, decel: float) -> None:
    import rtde_control

    control = construct(rtde_control.RTDEControlInterface)
    try:
        speed = 0.25
        assert bounded(control.moveL, FAR, speed, 1.2, True)
        _cruising(cb3, speed / 1.2)  # at cruise speed (the ramp takes 0.21 s)
        bounded(control.stopL, decel, True)  # asynchronous: returns while it brakes
        assert cb3.get('moving'), 'the arm froze instead of braking'
        (_, t_stop) = _last(cb3, 'stopl')
        rest = _rest(cb3)
        at_stop = _pose_at(cb3, t_stop)
        travelled = math.dist(rest[:3], at_stop[:3])
        expected = speed**2 / (2 * decel)
        assert abs(travelled - expected) <= speed * TICK_S + 1e-6, (travelled, expected)
        assert rest[1] > at_stop[1] and abs(rest[0] - 0.4) < 1e-9  # on along the path
        # a synchronous stopL returns at rest
        assert bounded(control.moveL, START, speed, 1.2, True)
        time.sleep(0.5 / TIME_SCALE)
        bounded(control.stopL, decel)
        assert not cb3.get('moving')
    finally:
        disconnect(control)


def test_stopl_brakes_from_the_slider_speed(cb3: EmulatorProcess) -> None:
    import rtde_control

    control = construct(rtde_control.RTDEControlInterface)
    try:
        cb3.call('set_speed_slider', 0.5)
        assert bounded(control.moveL, FAR, 0.25, 1.2, True)
        time.sleep(1.0 / TIME_SCALE)
        before = cb3.get('tcp_pose')
        bounded(control.stopL, 1.0)
        rest = cb3.get('tcp_pose')
        # From 0.125 m/s (half of 0.25): 7.8 mm; the pose read before the stop is a few
        # ticks earlier, so the arm went at least that far and less than at full speed.
        assert 0.125**2 / 2 - 1e-6 <= rest[1] - before[1] <= 0.25**2 / 2, rest[1] - before[1]
    finally:
        disconnect(control)


# -- safeguard and emergency stops -------------------------------------------------------


def test_safeguard_stop_pauses_then_resumes(cb3: EmulatorProcess) -> None:
    import rtde_control
    import rtde_receive

    control = construct(rtde_control.RTDEControlInterface)
    receive = construct(rtde_receive.RTDEReceiveInterface)
    try:
        cb3.call('fault_on_move', 1, 0.4, 'safeguard_stop')
        assert bounded(control.moveL, FAR, 0.25, 1.2) is False  # the program paused
        assert wait(lambda: receive.getSafetyStatusBits() == (1 << 4 | 1 << 10))
        assert receive.getSafetyMode() == 5 and receive.getRuntimeState() == 4
        assert receive.getRobotMode() == 7  # powered: a category 2 stop
        (_, t_stop) = _last(cb3, 'safeguard_stop')
        rest = _rest(cb3)
        travelled = math.dist(rest[:3], _pose_at(cb3, t_stop)[:3])
        assert abs(travelled - 0.25**2 / (2 * SAFETY_DECEL)) <= 0.25 * TICK_S + 1e-6
        assert rest[1] < FAR[1] - 0.05  # it stopped part way
        cb3.call('set_safeguard_stop', False)  # automatic reset: the program resumes
        assert wait(lambda: receive.getRuntimeState() == 2)
        assert receive.getSafetyStatusBits() == 1
        assert wait(lambda: cb3.get('tcp_pose') == pytest.approx(FAR), 5.0)  # the movel ends
        assert bounded(control.moveL, START, 0.5, 2.0) is True
    finally:
        disconnect(control, receive)


def test_emergency_stop_powers_the_arm_off(cb3: EmulatorProcess) -> None:
    import rtde_control
    import rtde_receive

    control = construct(rtde_control.RTDEControlInterface)
    receive = construct(rtde_receive.RTDEReceiveInterface)
    try:
        cb3.call('fault_on_move', 1, 0.4, 'emergency_stop')
        assert bounded(control.moveL, FAR, 0.25, 1.2) is False
        assert wait(lambda: receive.isEmergencyStopped())
        assert receive.getSafetyStatusBits() == (1 << 6 | 1 << 7 | 1 << 10)
        assert receive.getSafetyMode() == 7 and receive.getRuntimeState() == 1
        (_, t_stop) = _last(cb3, 'emergency_stop')
        rest = _rest(cb3)
        travelled = math.dist(rest[:3], _pose_at(cb3, t_stop)[:3])
        assert abs(travelled - 0.25**2 / (2 * SAFETY_DECEL)) <= 0.25 * TICK_S + 1e-6
        assert wait(lambda: receive.getRobotMode() == 3)  # at rest: power off, brakes on
        cb3.call('set_emergency_stop', False)
        assert wait(lambda: receive.getSafetyMode() == 1)
        assert receive.getRobotMode() == 3 and not control.isProgramRunning()
        assert _dashboard('robotmode') == 'Robotmode: POWER_OFF'
        _dashboard('power on')
        assert wait(lambda: receive.getRobotMode() == 5)
        _dashboard('brake release')
        assert wait(lambda: receive.getRobotMode() == 7)
        assert cb3.get('tcp_pose') == pytest.approx(rest)  # nothing moved meanwhile
    finally:
        disconnect(control, receive)
    control = construct(rtde_control.RTDEControlInterface)  # a new upload runs again
    try:
        assert bounded(control.moveL, START, 0.5, 2.0) is True
    finally:
        disconnect(control)


def test_violation_bits_stop_the_program(cb3: EmulatorProcess) -> None:
    import rtde_control
    import rtde_receive

    control = construct(rtde_control.RTDEControlInterface)
    receive = construct(rtde_receive.RTDEReceiveInterface)
    try:
        cb3.call('set_safety_bits', 1 << 8 | 1 << 10)
        assert wait(lambda: receive.getSafetyStatusBits() == 1 << 8 | 1 << 10)
        assert receive.getSafetyMode() == 8
        assert wait(lambda: not control.isProgramRunning())  # its own stream, a package on
        assert bounded(control.moveL, FAR, 0.25, 1.2) is False
        cb3.call('set_safety_bits', None)
        assert wait(lambda: receive.getSafetyStatusBits() == 1)
    finally:
        disconnect(control, receive)


# -- a stall after the probe -------------------------------------------------------------

_CONSTRUCT = """
import sys
from moransac_core.robot.ur_rtde_robot import probe_controller
probe_controller('127.0.0.1', 1.0)
print('probed', flush=True)
import rtde_receive
rtde_receive.RTDEReceiveInterface('127.0.0.1').disconnect()
print('constructed', flush=True)
"""


def _construct_in_child(timeout_s: float) -> str:
    """What a child that probes and then builds a receive interface printed in
    ``timeout_s`` (it is killed then: its constructor holds the GIL)."""
    child = subprocess.Popen([sys.executable, '-c', _CONSTRUCT], stdout=subprocess.PIPE,
                             stderr=subprocess.DEVNULL, text=True)
    try:
        out, _ = child.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        child.kill()
        out, _ = child.communicate()
    return out


def test_stall_after_probe_hangs_the_constructor(cb3: EmulatorProcess) -> None:
    cb3.call('stall_after_probe', True)
    assert _construct_in_child(2.5).split() == ['probed']  # the probe passed, then a hang
    assert _construct_in_child(2.5).split() == ['probed']  # and again on a retry
    cb3.call('stall_after_probe', False)
    assert _construct_in_child(10.0).split() == ['probed', 'constructed']
    cb3.call('stall_after_probe', True, False)  # one connection served, then silence
    probe_controller(HOST, 1.0)
    with pytest.raises(RobotTimeoutError, match='no answer'):
        probe_controller(HOST, 0.5)
    cb3.call('stall_after_probe', False)
    probe_controller(HOST, 1.0)


# -- TCP offset and payload --------------------------------------------------------------


def test_tcp_offset_and_payload(cb3: EmulatorProcess) -> None:
    import rtde_control
    import rtde_receive

    control = construct(rtde_control.RTDEControlInterface)
    receive = construct(rtde_receive.RTDEReceiveInterface)
    try:
        assert bounded(control.getTCPOffset) == pytest.approx([0.0] * 6)
        assert receive.getPayload() == 0.0
        offset = [0.0, 0.0, 0.12, 0.0, 0.0, 0.0]
        assert bounded(control.setTcp, offset)
        assert bounded(control.getTCPOffset) == pytest.approx(offset)
        # the flange stays put; the TCP, 12 cm along the tool z (base -z here), moves down
        assert wait(lambda: receive.getActualTCPPose()[2] == pytest.approx(0.35 - 0.12))
        assert bounded(control.setPayload, 0.8, [0.0, 0.0, 0.06])
        assert wait(lambda: receive.getPayload() == pytest.approx(0.8))
        assert receive.getPayloadCog() == pytest.approx([0.0, 0.0, 0.06])
        assert bounded(control.setTargetPayload, 1.5, [0.0, 0.0, 0.1])  # a no-op on a CB3
        (_, _, applied), _ = _last(cb3, 'set_target_payload')
        assert not applied
        time.sleep(0.05)
        assert receive.getPayload() == pytest.approx(0.8)
    finally:
        disconnect(control, receive)


# -- watchdog ----------------------------------------------------------------------------


@pytest.mark.parametrize('late_tick_s', [0.0, 0.25])
def test_watchdog_stops_the_program_when_kicks_stop(cb3: EmulatorProcess,
                                                    late_tick_s: float) -> None:
    # With a late tick (a loaded host runs the tick loop late; the starvation, 0.1 s wall on,
    # falls inside the gap), the controller it models still reacts in its own cycle.
    import rtde_control
    import rtde_receive

    control = construct(rtde_control.RTDEControlInterface)
    receive = construct(rtde_receive.RTDEReceiveInterface)
    try:
        hz = 5.0  # 0.2 s of emulator time, 0.1 s wall
        assert bounded(control.setWatchdog, hz)
        assert bounded(control.moveL, FAR, 0.25, 1.2, True)
        deadline = time.monotonic() + 0.4
        while time.monotonic() < deadline:  # kicked: the program runs on
            assert control.kickWatchdog()
            time.sleep(0.02)
        assert control.isProgramRunning() and cb3.get('moving')
        if late_tick_s:
            cb3.call('late_tick', late_tick_s)
        # no more kicks
        assert wait(lambda: receive.getRuntimeState() == 1, 2.0)
        (frequency, starved), t_stop = _last(cb3, 'watchdog_stop')
        assert frequency == hz and 1.0 / hz < starved <= 1.0 / hz + 2 * TICK_S + 1e-6
        rest = _rest(cb3)  # braked from where it was when the watchdog starved
        travelled = math.dist(rest[:3], _pose_at(cb3, t_stop)[:3])
        assert abs(travelled - 0.25**2 / (2 * SAFETY_DECEL)) <= 0.25 * TICK_S + 1e-6
        assert bounded(control.moveL, START, 0.25, 1.2) is False  # the script is gone
        assert cb3.get('watchdog_hz') is None
    finally:
        disconnect(control, receive)


def test_watchdog_starves_on_frozen_inputs(cb3: EmulatorProcess) -> None:
    import rtde_control

    control = construct(rtde_control.RTDEControlInterface)
    try:
        assert bounded(control.setWatchdog, 5.0)
        cb3.call('freeze_inputs', True)  # kicks are sent but never seen
        deadline = time.monotonic() + 0.5
        while time.monotonic() < deadline and cb3.get('program_running'):
            control.kickWatchdog()
            time.sleep(0.02)
        assert not cb3.get('program_running')
        _last(cb3, 'watchdog_stop')
    finally:
        cb3.call('freeze_inputs', False)
        disconnect(control)


# -- contact and force -------------------------------------------------------------------


def test_contact_force_is_a_spring_below_the_surface(cb3: EmulatorProcess) -> None:
    import rtde_receive

    receive = construct(rtde_receive.RTDEReceiveInterface)
    try:
        assert receive.getActualTCPForce() == pytest.approx([0.0] * 6)
        cb3.call('set_pose', [0.4, 0.0, SURFACE_Z - 0.004, *DOWN])
        assert wait(lambda: receive.getActualTCPForce()[2] == pytest.approx(STIFFNESS * 0.004))
        force = receive.getActualTCPForce()
        assert force[:2] == [0.0, 0.0] and force[3:] == [0.0, 0.0, 0.0]
        cb3.call('set_pose', [0.4, 0.0, SURFACE_Z + 0.001, *DOWN])
        assert wait(lambda: receive.getActualTCPForce()[2] == 0.0)
    finally:
        disconnect(receive)


def test_move_until_contact_does_nothing_on_a_cb3(cb3: EmulatorProcess) -> None:
    import rtde_control

    control = construct(rtde_control.RTDEControlInterface)
    try:
        cb3.call('set_pose', [0.4, 0.0, 0.1, *DOWN])
        start = time.monotonic()
        assert bounded(control.moveUntilContact, [0.0, 0.0, -0.05, 0.0, 0.0, 0.0]) is True
        assert time.monotonic() - start < 0.5 and not cb3.get('moving')
        assert cb3.get('tcp_pose')[2] == pytest.approx(0.1)  # ur_rtde's CB3 script is empty
        _last(cb3, 'move_until_contact')
        assert bounded(control.startContactDetection)
        assert bounded(control.readContactDetection) is True  # "contact" at once on a CB3
        assert bounded(control.stopContactDetection) is True
    finally:
        disconnect(control)


def test_move_until_contact_steps_back_to_the_surface(e_series: EmulatorProcess) -> None:
    import rtde_control
    import rtde_receive

    control = construct(rtde_control.RTDEControlInterface)
    receive = construct(rtde_receive.RTDEReceiveInterface)
    try:
        e_series.call('set_pose', [0.4, 0.0, SURFACE_Z + 0.04, *DOWN])
        speed = 0.1
        start = time.monotonic()
        assert bounded(control.moveUntilContact, [0.0, 0.0, -speed, 0.0, 0.0, 0.0]) is True
        # 4 cm at 0.1 m/s, a 3 m/s^2 stop, back at 0.25 m/s: about 0.5 s of emulator time
        assert time.monotonic() - start < 3.0
        (point,), _ = _last(e_series, 'contact')
        assert point[2] == pytest.approx(SURFACE_Z, abs=1e-9)
        pose = e_series.get('tcp_pose')
        assert pose == pytest.approx([0.4, 0.0, SURFACE_Z, *DOWN], abs=1e-9)
        assert not e_series.get('moving')
        assert receive.getActualTCPForce()[2] == pytest.approx(0.0, abs=1e-6)
        assert bounded(control.moveL, [0.4, 0.0, 0.2, *DOWN], 0.5, 2.0) is True
        # contact detection during a moveL down: it stops and steps back to the surface
        assert bounded(control.startContactDetection)
        assert bounded(control.moveL, [0.4, 0.0, SURFACE_Z - 0.02, *DOWN], 0.2, 1.0, True)
        assert wait(lambda: bounded(control.readContactDetection), 5.0)
        _rest(e_series)
        assert wait(lambda: e_series.get('tcp_pose')[2] == pytest.approx(SURFACE_Z), 5.0)
        assert bounded(control.stopContactDetection) is True
    finally:
        disconnect(control, receive)


def test_e_series_target_payload_and_manual_safeguard_reset(e_series: EmulatorProcess) -> None:
    import rtde_control
    import rtde_receive

    control = construct(rtde_control.RTDEControlInterface)
    receive = construct(rtde_receive.RTDEReceiveInterface)
    try:
        assert bounded(control.setTargetPayload, 1.5, [0.0, 0.0, 0.1])
        assert wait(lambda: receive.getPayload() == pytest.approx(1.5))
        assert bounded(control.setPayload, 0.7, [0.0, 0.0, 0.0])  # e-Series keeps the cog
        assert wait(lambda: receive.getPayload() == pytest.approx(0.7))
        assert receive.getPayloadCog() == pytest.approx([0.0, 0.0, 0.1])
        e_series.call('fault_on_move', 1, 0.3, 'safeguard_stop')
        assert bounded(control.moveL, FAR, 0.25, 1.2) is False
        _rest(e_series)
        e_series.call('set_safeguard_stop', False)
        time.sleep(0.1)
        assert receive.getRuntimeState() == 4  # a reset input is configured: still paused
        assert _dashboard('play') == 'Starting program'
        assert wait(lambda: receive.getRuntimeState() == 2)
        assert wait(lambda: e_series.get('tcp_pose') == pytest.approx(FAR), 5.0)
    finally:
        disconnect(control, receive)


def test_local_mode_refuses_the_dashboard_and_network_programs(
        e_series: EmulatorProcess) -> None:
    import rtde_control

    control = construct(rtde_control.RTDEControlInterface)  # uploaded in Remote Control
    try:
        assert _dashboard('is in remote control') == 'true'
        e_series.call('set_remote_control', False)  # the pendant's toggle
        assert _dashboard('is in remote control') == 'false'
        for command in ('stop', 'play', 'pause', 'power on', 'brake release'):
            assert _dashboard(command) == LOCAL_MODE_REFUSAL, command
        assert _dashboard('robotmode') == 'Robotmode: RUNNING'  # queries are answered
        # The program already running runs on: it moves the arm, a dashboard stop does not
        # end it, and no program sent over the network replaces it.
        assert bounded(control.moveL, FAR, 0.25, 1.2, True)
        assert wait(lambda: e_series.get('moving'))
        with socket.create_connection((HOST, 30002), timeout=2.0) as conn:
            conn.sendall(b'def other():\n  textmsg("hi")\nend\n')
        assert wait(lambda: len(e_series.get('scripts')) == 2)
        assert e_series.get('program_running') and e_series.get('moving')
        e_series.call('set_remote_control', True)
        assert _dashboard('stop') == 'Stopped'
        assert not e_series.get('program_running')
    finally:
        disconnect(control)


def test_a_wall_clock_watchdog_counts_wall_seconds(e_series: EmulatorProcess) -> None:
    import rtde_control

    control = construct(rtde_control.RTDEControlInterface)
    try:
        hz = 2.0  # 0.5 s
        assert bounded(control.setWatchdog, hz)
        deadline = time.monotonic() + 1.2
        # Every 0.3 s wall: 0.6 s of emulator time, which an emulator-clock watchdog would
        # not survive; a wall-clock one has 0.2 s to spare for a loaded machine.
        while time.monotonic() < deadline:
            assert control.kickWatchdog()
            time.sleep(0.3)
        assert e_series.get('program_running')  # counted in wall seconds it was fed
        assert wait(lambda: not e_series.get('program_running'), 2.0)
        (_, starved), _ = _last(e_series, 'watchdog_stop')
        # Found at the first tick past the limit; a loaded machine may run that tick late.
        assert 1.0 / hz < starved <= 1.0 / hz + 0.1, starved
    finally:
        disconnect(control)


def test_config_round_trips_to_the_child() -> None:
    from moransac_core.testing.ur_emulator.process import config_from_json, config_to_json

    assert asdict(config_from_json(config_to_json(E_SERIES))) == asdict(E_SERIES)


def test_a_turn_heavy_movel_is_timed_by_its_rotation_and_the_client_agrees() -> None:
    from moransac_core.robot.sim import move_duration_s

    # A quarter turn about the tool axis with a 1 cm shift, at 0.1 m/s, 0.5 m/s^2: the
    # rotation (0.4 rad/s, 2 rad/s^2 over the rotation vectors' distance) sets the time.
    start = [0.4, 0.0, 0.3, math.pi, 0.0, 0.0]
    target = [0.41, 0.0, 0.3, math.pi / math.sqrt(2), math.pi / math.sqrt(2), 0.0]
    move = LinearMove(start, target, 0.1, 0.5, t0=0.0)
    angle = math.dist(start[3:], target[3:])
    assert move.duration_s == pytest.approx(angle / 0.4 + 0.4 / 2.0)
    assert move.duration_s > 10 * (0.01 / 0.1)  # far longer than the shift alone
    # Half way in time, half way along both (a symmetric profile), position and rotation.
    half = move.pose(move.duration_s / 2)
    assert half == pytest.approx([a + (b - a) / 2 for a, b in zip(start, target, strict=True)],
                                 abs=1e-9)
    assert move.speed(move.duration_s / 2) == pytest.approx(0.01 * 0.4 / angle)
    # The client's bound on the move is never shorter than the controller's time for it.
    assert move_duration_s(start, target, 0.1, 0.5) >= move.duration_s - 1e-9
