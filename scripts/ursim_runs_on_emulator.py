#!/usr/bin/env python3
"""
Run docs/URSIM.md's runs against the loopback UR emulator and print what each gave.

The emulator is the one of the tests (moransac_core.testing.ur_emulator), in a child process on
the real UR ports, at real time, driven by the real ur_rtde client through the robot layer; the
results are the "emulator" column of docs/URSIM.md, the reference a URSim run is compared with.
It needs ur_rtde and free UR ports (stop URSim first) and takes about five minutes (the 10 %
slider pick and the slider held at 0 are slow by design). Not part of the test suite.

    python3 scripts/ursim_runs_on_emulator.py            # all runs
    python3 scripts/ursim_runs_on_emulator.py --runs 1 2 8
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from moransac_core.robot import (
    HandEye,
    PickConfig,
    PickController,
    RobotConfig,
    RobotError,
    RobotSetup,
    UrRtdeRobot,
    make_robot,
)
from moransac_core.testing.ur_emulator import EmulatorConfig, VacuumModel
from moransac_core.testing.ur_emulator.process import EmulatorProcess, port_lock

ROOT = Path(__file__).resolve().parents[1]
#: A target in the camera frame of the observe pose: its top at z 0.05 m in the base frame.
POINT_CAM, APPROACH_CAM = (0.05, 0.075, 0.40), (0.0, 0.0, 1.0)


def _setup(**driver: Any) -> RobotSetup:
    config = RobotConfig(**{'backend': 'ur_rtde', 'ip': '127.0.0.1', 'dry_run': False, **driver})
    return RobotSetup(driver=config, pick=PickConfig(), hand_eye=HandEye(calibrated=True))


def _wait(predicate: Callable[[], bool], timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return False


@contextlib.contextmanager
def _robot(em: EmulatorProcess, **driver: Any) -> Iterator[tuple[RobotSetup, Any]]:
    em.call('reset')
    setup = _setup(**driver)
    robot = make_robot(setup)
    robot.connect()
    try:
        yield setup, robot
    finally:
        robot.close()


def _moves(em: EmulatorProcess) -> int:
    return sum(1 for name, _, _ in em.get('commands') if name == 'movel')


def _hardware_check(*flags: str) -> tuple[int, str]:
    done = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'ur5_hardware_check.py'),
                           '--ip', '127.0.0.1', *flags], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)
    return done.returncode, done.stdout + done.stderr


def run_read_only(em: EmulatorProcess) -> str:
    em.call('reset')
    code, out = _hardware_check()
    lines = [line for line in out.splitlines() if line.startswith(('TCP pose', 'vacuum',
                                                                   'protective'))]
    return f'exit {code}; {"; ".join(lines)}; moves sent: {_moves(em)}'


def run_safety_states(em: EmulatorProcess) -> str:
    out = []
    em.call('reset')
    robot = UrRtdeRobot(_setup(dry_run=True).driver)  # the receive interface, reads only
    robot.connect()
    try:
        for name, on, off in (
                ('e-stop', lambda: em.call('set_emergency_stop', True),
                 lambda: em.call('set_emergency_stop', False)),
                ('safeguard', lambda: em.call('set_safeguard_stop', True),
                 lambda: em.call('set_safeguard_stop', False)),
                ('protective', lambda: em.call('set_protective_stop', True),
                 lambda: em.call('set_protective_stop', False))):
            on()
            time.sleep(0.3)
            out.append(f'{name}: bits {em.get("safety_status_bits")} safety mode '
                       f'{em.get("safety_mode")} robot mode {em.get("robot_mode")} runtime '
                       f'{em.get("runtime_state")}, stopped {robot.protective_stopped()}')
            off()
            if name == 'e-stop':  # powered off at rest: power on, brake release
                em.call('power_on')
                em.call('brake_release')
            time.sleep(0.3)
    finally:
        robot.close()
    return '; '.join(out)


def run_dry_run(em: EmulatorProcess) -> str:
    with _robot(em, dry_run=True) as (setup, robot):
        outcome = PickController(robot, setup).pick(POINT_CAM, APPROACH_CAM, robot.tcp_pose())
        names = [w.name for w in outcome.plan.waypoints] if outcome.plan else []
        return (f'planned {outcome.ok and outcome.dry_run} ({outcome.reason or "ok"}): '
                f'{", ".join(names)}; moves sent: {_moves(em)}')


def run_hardware_motion(em: EmulatorProcess) -> str:
    em.call('reset')
    code, out = _hardware_check('--enable-motion', '--yes')
    lines = [line for line in out.splitlines() if line.startswith(('up', 'back', 'suction on',
                                                                   'suction off'))]
    return f'exit {code}; {"; ".join(lines)}; moves sent: {_moves(em)}'


def run_slider(em: EmulatorProcess) -> str:
    out = []
    for slider in (0.1, 0.25, 1.0):
        with _robot(em) as (setup, robot):
            em.call('set_speed_slider', slider)
            start = time.monotonic()
            outcome = PickController(robot, setup).pick(POINT_CAM, APPROACH_CAM,
                                                        robot.tcp_pose())
            out.append(f'{slider:.0%}: {"ok" if outcome.ok else outcome.reason} in '
                       f'{time.monotonic() - start:.1f} s')
    with _robot(em) as (_, robot):
        pose = robot.tcp_pose()
        target = [pose[0], pose[1] + 0.2, *pose[2:]]
        timer = threading.Timer(0.5, em.call, ('set_speed_slider', 0.0))
        timer.start()
        start = time.monotonic()
        try:
            robot.move_linear(target, 0.1, 1.2)
            result = 'arrived (unexpected)'
        except RobotError as error:
            result = type(error).__name__
        stopl = any(name == 'stopl' for name, _, _ in em.get('commands'))
        out.append(f'slider to 0 mid-move: {result} after {time.monotonic() - start:.1f} s, '
                   f'stopL sent {stopl}')
    return '; '.join(out)


def _carrying(em: EmulatorProcess) -> bool:
    return bool(em.get('suction_on') and em.get('moving') and em.get('tcp_pose')[2] > 0.155)


def _pick_into(result: list[Any], robot: Any, setup: RobotSetup) -> None:
    result.append(PickController(robot, setup).pick(POINT_CAM, APPROACH_CAM, robot.tcp_pose()))


def run_stops(em: EmulatorProcess) -> str:
    out = []
    for name in ('e-stop', 'safeguard', '~/stop'):
        with _robot(em) as (setup, robot):
            em.call('set_speed_slider', 0.25)
            result: list[Any] = []
            picking = threading.Thread(target=_pick_into, args=(result, robot, setup))
            picking.start()
            _wait(lambda: _carrying(em), 60.0)
            if name == 'e-stop':
                em.call('set_emergency_stop', True)
            elif name == 'safeguard':
                em.call('set_safeguard_stop', True)
            else:
                robot.request_stop()
            picking.join(30.0)
            _wait(lambda: not em.get('moving'), 5.0)
            rest = em.get('tcp_pose')
            (outcome,) = result
            held = 'held' if em.get('suction_on') else 'RELEASED'
            if name == 'safeguard':
                em.call('set_safeguard_stop', False)
                time.sleep(1.5)
                moved = 1e3 * math.dist(rest[:3], em.get('tcp_pose')[:3])
                after = f', {moved:.1f} mm moved after the reset'
            else:
                after = ''
            out.append(f'{name}: {type(outcome.error).__name__} at stage {outcome.stage}, '
                       f'rest z {rest[2]:.3f} m, part {held}{after}')
            em.call('set_emergency_stop', False)
            robot.clear_stop()
    return '; '.join(out)


def run_local_mode(em: EmulatorProcess) -> str:
    with _robot(em) as (setup, robot):
        em.call('set_remote_control', False)
        em.call('fault_on_move', 1, 0.5, 'safeguard_stop')
        em.call('set_pose', [0.45, 0.15, 0.25, math.pi, 0.0, 0.0])
        start = time.monotonic()
        try:
            PickController(robot, setup).observe()
            result = 'arrived (unexpected)'
        except RobotError as error:
            result = type(error).__name__
        ended = time.monotonic() - start
        rest = em.get('tcp_pose')
        em.call('set_safeguard_stop', False)
        time.sleep(1.5)
        moved = 1e3 * math.dist(rest[:3], em.get('tcp_pose')[:3])
        how = [n for n, _, _ in em.get('commands') if n in ('watchdog_stop', 'stop_script')]
        return (f'observe: {result} in {ended:.1f} s; dashboard stop answered '
                f'{"refused" if "stop" in em.get("dashboard_log") else "not asked"}; ended by '
                f'{how or "nothing"}; {moved:.1f} mm moved after the reset')


def run_watchdog(em: EmulatorProcess) -> str:
    with _robot(em, move_timeout_margin_s=30.0) as (_, robot):
        pose = robot.tcp_pose()
        target = [0.45, 0.15, 0.30, *pose[3:]]

        def move() -> None:
            with contextlib.suppress(RobotError):  # it does not arrive, and says so
                robot.move_linear(target, 0.05, 0.5)

        mover = threading.Thread(target=move)
        mover.start()
        _wait(lambda: em.get('moving'), 5.0)
        os.kill(robot.pid, signal.SIGSTOP)
        start = time.monotonic()
        try:
            _wait(lambda: not em.get('program_running'), 5.0)
            stopped = time.monotonic() - start
            _wait(lambda: not em.get('moving'), 5.0)
            short = target[1] - em.get('tcp_pose')[1]
        finally:
            os.kill(robot.pid, signal.SIGCONT)
        mover.join(60.0)
        (_, (hz, starved), _), = [c for c in em.get('commands') if c[0] == 'watchdog_stop']
        return (f'worker frozen mid-move: program stopped {stopped:.2f} s later (watchdog '
                f'{hz:g} Hz, starved {starved:.2f} s), arm at rest {short * 1e3:.0f} mm short')


def run_cell(em: EmulatorProcess) -> str:
    out = []
    with _robot(em) as (setup, _):
        out.append(f'connect checked TCP {list(setup.driver.tcp_offset)}, payload '
                   f'{setup.driver.payload_kg} kg: ok')
    try:
        with _robot(em, tcp_offset=(0.0, 0.0, 0.20, 0.0, 0.0, 0.0)):
            out.append('a 20 cm TCP in the config: connected (unexpected)')
    except RobotError as error:
        out.append(f'a 20 cm TCP in the config: {type(error).__name__}')
    with _robot(em, cell_check='set', payload_kg=0.8):
        out.append(f'cell_check set: payload now {em.get("payload")[0]:.2f} kg')
    return '; '.join(out)


RUNS: dict[int, tuple[str, Callable[[EmulatorProcess], str]]] = {
    1: ('read only', run_read_only),
    2: ('safety states', run_safety_states),
    3: ('dry run', run_dry_run),
    4: ('hardware check with motion', run_hardware_motion),
    5: ('picks at 10 %, 25 %, 100 %; slider to 0', run_slider),
    6: ('stops mid-transfer at 25 %', run_stops),
    7: ('watchdog', run_watchdog),
    8: ('TCP and payload', run_cell),
    9: ('safeguard stop in Local mode', run_local_mode),
}


def main(argv: list[str] | None = None) -> int:
    """Run the chosen runs; print one markdown row each. 0 when every run ran."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--runs', type=int, nargs='+', default=sorted(RUNS),
                        choices=sorted(RUNS), help='which runs (default: all)')
    args = parser.parse_args(argv)
    vacuum = VacuumModel(contact_z_m=0.05)
    cb3 = EmulatorConfig(time_scale=1.0, vacuum=vacuum)  # a CB3 UR5, as the cell's
    e_series = EmulatorConfig(time_scale=1.0, vacuum=vacuum, controller_version=(5, 11, 1, 0),
                              polyscope_version='URSoftware 5.11.1.108318 (Dec 06 2021)')
    failed = 0
    print('| run | emulator result |\n|---|---|')
    with port_lock(60.0) as locked:
        if not locked:
            print('another UR emulator holds the port lock', file=sys.stderr)
            return 2
        for config, numbers in ((cb3, [n for n in args.runs if n != 9]),
                                (e_series, [n for n in args.runs if n == 9])):
            if not numbers:
                continue
            with EmulatorProcess(config) as em:
                for number in numbers:
                    name, run = RUNS[number]
                    print(f'[{time.strftime("%H:%M:%S")}] run {number}: {name} ...',
                          file=sys.stderr, flush=True)
                    try:
                        result = run(em)
                    except Exception as error:  # a run that breaks is reported, the rest go on
                        failed += 1
                        result = f'FAILED: {type(error).__name__}: {error}'
                    print(f'| {number}. {name} | {result} |', flush=True)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
