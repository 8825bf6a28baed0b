"""
The cell as the real ur_rtde client meets it, through make_robot's worker process and the
emulator (issue 14, findings 2, 3 and 5): a TCP or payload other than the configuration's is
refused at connect (or set, when asked); a controller that stalls after answering the port
probe fails the connect in bounded time; a safeguard stop during observe, a pick or clearing
is its typed error, a sealed part kept on the cup, and the arm does not resume the
interrupted move when the safeguard closes, whether the dashboard ends the program or refuses
to (Local mode: the starved watchdog ends it; issue 24); a stop requested mid-transfer leaves
the part held until it is placed; a release over the I/O link uploads no script; a worker
frozen mid-move starves ur_rtde's watchdog, which stops the arm.
"""

from __future__ import annotations

import math
import os
import signal
import threading
import time
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest
from helpers import running_emulator
from test_robot_faults import APPROACH_CAM, POINT_CAM, _setup

from moransac_core.grasp import GraspCandidates, GraspSelection
from moransac_core.robot import (
    CellSetupError,
    MotionStoppedError,
    PickController,
    Robot,
    RobotTimeoutError,
    SafeguardStopError,
    make_robot,
)
from moransac_core.robot.clearing import TableClearer
from moransac_core.robot.process_robot import END_WAIT_S, ProcessRobot
from moransac_core.testing.ur_emulator.process import EmulatorProcess

pytestmark = [pytest.mark.realtime, pytest.mark.timeout(300)]


@pytest.fixture(scope='module')
def emulator() -> Iterator[EmulatorProcess]:
    with running_emulator(time_scale=1.0) as process:  # real time: the watchdog's clock
        yield process


def _robot(emulator: EmulatorProcess, **driver: object):
    emulator.call('reset')
    setup = _setup()
    setup = replace(setup, driver=replace(setup.driver, **driver))
    return setup, make_robot(setup)


def test_a_tcp_other_than_the_configured_one_is_refused_or_set(
        emulator: EmulatorProcess) -> None:
    expected = (0.0, 0.0, 0.20, 0.0, 0.0, 0.0)  # the config says 20 cm, the pendant 15 cm
    _, robot = _robot(emulator, tcp_offset=expected)
    with pytest.raises(CellSetupError, match=r'has the TCP \[0\.0, 0\.0, 0\.15'):
        robot.connect()
    assert not robot.is_connected
    assert not any(name == 'movel' for name, _, _ in emulator.get('commands'))
    _, robot = _robot(emulator, tcp_offset=expected, cell_check='set', payload_kg=0.8)
    robot.connect()
    try:
        assert emulator.get('tcp_offset') == pytest.approx(list(expected))
        assert emulator.get('payload')[0] == pytest.approx(0.8)
    finally:
        robot.close()
    _, robot = _robot(emulator, payload_kg=1.5)
    with pytest.raises(CellSetupError, match=r'payload of 0\.500 kg'):
        robot.connect()


def test_a_controller_that_stalls_after_the_probe_fails_the_connect_in_bounded_time(
        emulator: EmulatorProcess) -> None:
    _, robot = _robot(emulator)
    assert isinstance(robot, ProcessRobot)
    emulator.call('stall_after_probe', True)
    start = time.monotonic()
    try:
        with pytest.raises(RobotTimeoutError, match='no answer'):
            robot.connect()
        elapsed = time.monotonic() - start
        # The guarantee: once the worker runs, the connect ends within the robot's deadline
        # (every attempt's constructors and close), then the frozen worker is killed (one
        # join). The worker's start (an interpreter and its imports: 0.4 s quiet, seconds on
        # a loaded machine) is measured, not guessed; 0.5 s covers this test's own calls.
        assert robot.last_start_s is not None
        bound = robot.last_start_s + robot.connect_deadline_s + END_WAIT_S + 0.5
        assert elapsed < bound, (
            f'{elapsed:.2f} s: worker start {robot.last_start_s:.2f} s, deadline '
            f'{robot.connect_deadline_s:.2f} s')
    finally:
        emulator.call('stall_after_probe', False)
        robot.close()
    robot.connect()  # the controller answers again: a fresh worker connects
    robot.close()


def _stays_after_the_safeguard_closes(emulator: EmulatorProcess, dashboard: str) -> None:
    """Check the program was ended, by the dashboard or (refused) by the starved watchdog;
    close the light curtain (no reset input: a paused program would resume) and check the arm
    stays where the safeguard stop left it."""
    assert not emulator.get('program_running')  # ended, not paused
    ends = [name for name, _, _ in emulator.get('commands') if name == 'watchdog_stop']
    assert 'stop' in emulator.get('dashboard_log')
    assert bool(ends) == (dashboard == 'refused'), ends
    stopped = emulator.get('tcp_pose')
    emulator.call('set_safeguard_stop', False)
    time.sleep(1.5)
    assert not emulator.get('moving')
    assert emulator.get('tcp_pose') == pytest.approx(stopped, abs=1e-3)


def _connect(emulator: EmulatorProcess, robot: Robot, dashboard: str) -> None:
    """Connect; with the dashboard ``refused``, then switch the e-Series to Local mode (the
    program runs on, as one the pendant started with the ExternalControl URCap would)."""
    robot.connect()
    if dashboard == 'refused':
        emulator.call('set_remote_control', False)


#: A dashboard that obeys (Remote Control, a CB3) and one that refuses (Local mode).
DASHBOARDS = pytest.mark.parametrize('dashboard', ['obeys', 'refused'])


@DASHBOARDS
def test_a_safeguard_stop_mid_lift_stops_the_pick_and_the_arm_stays_stopped(
        emulator: EmulatorProcess, dashboard: str) -> None:
    setup, robot = _robot(emulator)
    _connect(emulator, robot, dashboard)
    try:
        emulator.call('fault_on_move', 3, 0.5, 'safeguard_stop')  # the lift, object held
        outcome = PickController(robot, setup).pick(POINT_CAM, APPROACH_CAM, robot.tcp_pose())
        assert not outcome.ok and outcome.stage == 'lift', outcome.reason
        assert isinstance(outcome.error, SafeguardStopError), outcome.reason
        assert 'could not be ended' not in outcome.reason
        # The object was sealed: the hold rule keeps it on the cup, nothing let go.
        assert outcome.held and not outcome.released, outcome.reason
        assert emulator.get('suction_on') and not emulator.get('releases'), outcome.reason
        # The interrupted lift must not go on by itself.
        _stays_after_the_safeguard_closes(emulator, dashboard)
    finally:
        robot.close()


@DASHBOARDS
def test_a_safeguard_stop_during_observe_ends_the_program_and_the_arm_stays(
        emulator: EmulatorProcess, dashboard: str) -> None:
    setup, robot = _robot(emulator)
    emulator.call('set_pose', [0.45, 0.15, 0.25, math.pi, 0.0, 0.0])
    _connect(emulator, robot, dashboard)
    try:
        emulator.call('fault_on_move', 1, 0.5, 'safeguard_stop')  # half way to observe
        with pytest.raises(SafeguardStopError) as stopped:
            PickController(robot, setup).observe()
        assert 'could not be ended' not in str(stopped.value)
        _stays_after_the_safeguard_closes(emulator, dashboard)
    finally:
        robot.close()


@DASHBOARDS
def test_a_safeguard_stop_while_clearing_stops_it_and_the_arm_stays(
        emulator: EmulatorProcess, dashboard: str) -> None:
    setup, robot = _robot(emulator)
    _connect(emulator, robot, dashboard)
    point, approach = np.array([POINT_CAM]), np.array([APPROACH_CAM])
    selection = GraspSelection(GraspCandidates(np.array([0.1]), point, approach,
                                               np.array([1])), (), 1, None, None)
    try:
        emulator.call('fault_on_move', 1, 0.5, 'safeguard_stop')  # on the way to the object
        report = TableClearer(PickController(robot, setup)).clear(
            lambda: (selection, robot.tcp_pose()))
        (attempt,) = report.attempts
        assert isinstance(attempt.outcome.error, SafeguardStopError), report.stopped
        assert 'could not be ended' not in attempt.outcome.reason
        assert report.stopped.startswith('arm fault'), report.stopped
        _stays_after_the_safeguard_closes(emulator, dashboard)
    finally:
        robot.close()


def test_a_stop_mid_transfer_holds_the_part_and_its_payload_until_it_is_placed(
        emulator: EmulatorProcess) -> None:
    setup, _ = _robot(emulator)
    setup = replace(setup, driver=replace(setup.driver, object_mass_kg=1.2))
    robot = make_robot(setup)
    robot.connect()
    tool_kg = setup.driver.payload_kg
    assert emulator.get('payload')[0] == pytest.approx(tool_kg)
    controller = PickController(robot, setup)
    outcome = []
    picking = threading.Thread(target=lambda: outcome.append(
        controller.pick(POINT_CAM, APPROACH_CAM, robot.tcp_pose())))
    picking.start()
    try:
        # Above the lift's top (0.145 m) with suction on and moving: carrying to the place.
        assert _wait(lambda: emulator.get('suction_on') and emulator.get('moving')
                     and emulator.get('tcp_pose')[2] > 0.155, 20.0)
        robot.request_stop()  # what ~/stop does
        picking.join(10.0)
        (result,) = outcome
        assert isinstance(result.error, MotionStoppedError), result.reason
        assert result.held and not result.released, result.reason
        stopped = emulator.get('tcp_pose')
        time.sleep(1.0)  # a while later: still held, still at rest where it stopped
        assert emulator.get('suction_on') and not emulator.get('releases')
        assert not emulator.get('moving')
        assert emulator.get('tcp_pose') == pytest.approx(stopped, abs=1e-3)
        assert emulator.get('payload')[0] == pytest.approx(tool_kg + 1.2)  # what it carries
        robot.clear_stop()  # the operator's next request
        placed = controller.place_held()
        assert placed.ok, placed.reason
        (pose, held, _), = emulator.get('releases')
        assert held and pose[2] == pytest.approx(setup.pick.place_pose[2], abs=2e-3), pose
        assert not emulator.get('suction_on')
        assert emulator.get('payload')[0] == pytest.approx(tool_kg)  # the tool alone again
    finally:
        picking.join(10.0)
        robot.close()


def test_a_release_over_the_io_link_uploads_no_script_and_takes_no_arm(
        emulator: EmulatorProcess) -> None:
    # What the node's release retry and ~/release do (finding 4 of issue 24).
    _, robot = _robot(emulator)
    robot.connect()
    robot.suction(True)
    robot.close()  # the link dropped; the control script stops with its watchdog
    assert _wait(lambda: not emulator.get('program_running'), 3.0)
    scripts = len(emulator.get('scripts'))
    robot.connect_io()
    try:
        assert robot.is_connected and not robot.is_motion_ready
        robot.suction(False)
        assert not emulator.get('suction_on')
        assert len(emulator.get('scripts')) == scripts  # nothing uploaded, no program ended
        assert not emulator.get('program_running')
        robot.connect()  # motion needs the full link: the script is uploaded now
        assert len(emulator.get('scripts')) == scripts + 1 and robot.is_motion_ready
    finally:
        robot.close()


def test_a_worker_frozen_mid_move_starves_the_watchdog_and_the_arm_stops(
        emulator: EmulatorProcess) -> None:
    _, robot = _robot(emulator, move_timeout_margin_s=30.0)
    robot.connect()
    outcome: dict[str, BaseException] = {}
    start_pose = robot.tcp_pose()
    target = [0.45, 0.15, 0.30, *start_pose[3:]]

    def move() -> None:
        try:
            robot.move_linear(target, 0.05, 0.5)  # about 3.5 s
        except BaseException as error:
            outcome['error'] = error

    mover = threading.Thread(target=move)
    mover.start()
    try:
        assert _wait(lambda: emulator.get('moving'), 5.0)
        os.kill(robot.pid, signal.SIGSTOP)  # frozen: no more kicks, nobody to send stopL
        try:
            # The 1 Hz watchdog allows 1 s; the arm then brakes to rest, short of the target.
            assert _wait(lambda: not emulator.get('moving'), 3.0)
            assert any(name == 'watchdog_stop' for name, _, _ in emulator.get('commands'))
            assert not emulator.get('program_running')
            assert emulator.get('tcp_pose')[1] < target[1] - 0.05
        finally:
            os.kill(robot.pid, signal.SIGCONT)
        mover.join(30.0)
        assert 'error' in outcome  # the move did not arrive, and said so
    finally:
        robot.close()


def _wait(predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return False
