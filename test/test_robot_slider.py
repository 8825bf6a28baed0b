"""
The pendant's speed slider, at real time (issue 14, finding 1): the real ur_rtde client in
its worker process against the emulator, which stretches every move by the slider.

A move's bound used to be its duration at full speed plus a margin, so at 25 % the contact
move overran it; the link was then marked broken, no stopL was sent, and the emulated arm
went on descending. Now a pick completes at 100 %, 25 % and 10 %, and a slider held so low
that a move overruns even its stretched bound ends in a stopped arm with suction off.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import replace

import pytest
from helpers import running_emulator
from test_robot_faults import APPROACH_CAM, POINT_CAM, _setup

from moransac_core.robot import PickController, RobotTimeoutError, make_robot
from moransac_core.testing.ur_emulator.process import EmulatorProcess

pytestmark = [pytest.mark.realtime, pytest.mark.timeout(300)]


@pytest.fixture(scope='module')
def emulator() -> Iterator[EmulatorProcess]:
    with running_emulator(time_scale=1.0) as process:  # real time: bounds near their limits
        yield process


def _pick_at(emulator: EmulatorProcess, slider: float, **driver: object):
    """One pick at ``slider`` through make_robot's worker: its outcome, wall seconds, robot
    (connected still; the caller closes it)."""
    emulator.call('reset')
    emulator.call('set_speed_slider', slider)
    setup = _setup()
    setup = replace(setup, driver=replace(setup.driver, **driver))
    robot = make_robot(setup)
    robot.connect()
    start = time.monotonic()
    try:
        outcome = PickController(robot, setup).pick(POINT_CAM, APPROACH_CAM, robot.tcp_pose())
    except BaseException:
        robot.close()
        raise
    return outcome, time.monotonic() - start, robot


def _stopl_sent(emulator: EmulatorProcess) -> bool:
    return any(name == 'stopl' for name, _, _ in emulator.get('commands'))


# 10 % is the slowest an operator starts at (60 s a pick at real time); 25 % lies between it
# and full speed, and is run by scripts/ursim_runs_on_emulator.py (docs/URSIM.md, run 5).
@pytest.mark.parametrize('slider', [1.0, 0.10])
def test_a_pick_completes_at_every_slider_setting(emulator: EmulatorProcess,
                                                  slider: float) -> None:
    outcome, elapsed, robot = _pick_at(emulator, slider)
    try:
        assert outcome.ok, outcome.reason
        assert not emulator.get('suction_on') and not emulator.get('moving')
        # One stopL: the seal stopped the approach (pick.contact: vacuum); no move overran.
        stops = [name for name, _, _ in emulator.get('commands') if name == 'stopl']
        assert stops == ['stopl'], emulator.get('commands')
        if slider < 1.0:  # the moves really ran slower: the slider was applied
            assert elapsed > 2.0 / slider * 0.25, elapsed
    finally:
        robot.close()


def test_a_slider_held_near_zero_ends_in_a_stopped_arm_with_suction_off(
        emulator: EmulatorProcess) -> None:
    outcome, elapsed, robot = _pick_at(emulator, 0.02, min_speed_scaling=0.5,
                                       move_timeout_margin_s=0.2)
    try:
        assert not outcome.ok and isinstance(outcome.error, RobotTimeoutError), outcome.reason
        assert 'the arm was stopped' in outcome.reason and outcome.stage == 'pre_grasp'
        assert outcome.released and not emulator.get('suction_on')
        assert not emulator.get('moving') and _stopl_sent(emulator)  # stopped, not going on
        assert elapsed < 15.0, elapsed
        assert robot.is_connected  # the link was not blamed for a slow arm
    finally:
        robot.close()


def test_a_requested_stop_reaches_the_arm_through_the_worker(
        emulator: EmulatorProcess) -> None:
    import threading

    emulator.call('reset')
    emulator.call('set_speed_slider', 0.2)
    setup = _setup()
    setup = replace(setup, driver=replace(setup.driver, move_timeout_margin_s=30.0))
    robot = make_robot(setup)
    robot.connect()
    try:
        target = [0.45, 0.05, 0.25, *robot.tcp_pose()[3:]]
        threading.Timer(0.8, robot.request_stop).start()
        start = time.monotonic()
        from moransac_core.robot import MotionStoppedError

        with pytest.raises(MotionStoppedError, match='stopped on request'):
            robot.move_linear(target, 0.25, 1.2)
        assert time.monotonic() - start < 3.0
        assert not emulator.get('moving') and emulator.get('commands')[-1][0] == 'stopl'
        assert emulator.get('tcp_pose') != pytest.approx(target)  # stopped on the way
        robot.clear_stop()
        robot.move_linear(robot.tcp_pose(), 0.25, 1.2)  # the next move runs again
    finally:
        robot.close()


def test_registers_held_by_another_client_are_one_clear_error(
        emulator: EmulatorProcess) -> None:
    # The real ur_rtde client against a controller whose input registers a fieldbus adapter
    # holds: ur_rtde throws "One of the RTDE input registers are already in use"; the robot
    # names the cause and the way out, once, without retrying.
    from moransac_core.robot import RegistersInUseError

    emulator.call('reset')
    emulator.call('set_registers_in_use', True)
    robot = make_robot(_setup())
    try:
        with pytest.raises(RegistersInUseError, match='taken by another client') as caught:
            robot.connect()
        assert 'EtherNet/IP' in str(caught.value) and not robot.is_connected
    finally:
        robot.close()
        emulator.call('set_registers_in_use', False)
