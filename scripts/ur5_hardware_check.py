#!/usr/bin/env python3
"""
Check a live UR5 before letting moransac move it; not part of the test suite.

Without ``--enable-motion`` it only reads: it connects the receive interface (nothing that
moves or switches an output is even constructed), prints the TCP pose, whether it lies inside
the safety envelope of ``config/robot.yaml``, the vacuum input, the safety status and the
hand-eye state. With ``--enable-motion`` it also opens the control interface, which checks
the controller's TCP offset and payload against the config (``robot.cell_check``), moves the
TCP ``--up-m`` straight up and back at ``--speed-m-s`` and pulses the suction output for
``--pulse-s``, reading the vacuum input while it is on; suction is switched off whatever
happens.

    python3 scripts/ur5_hardware_check.py --ip 192.168.1.10
    python3 scripts/ur5_hardware_check.py --ip 192.168.1.10 --enable-motion
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from moransac_core.errors import ConfigError
from moransac_core.robot import RobotError, SafetyError, UrRtdeRobot, load_robot_config
from moransac_core.robot.safety import check_motion, check_pose

DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'robot.yaml'


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--ip', help='controller address (default: robot.ip of the config)')
    parser.add_argument('--config', type=Path, default=DEFAULT_CONFIG,
                        help='robot YAML (default: %(default)s)')
    parser.add_argument('--enable-motion', action='store_true',
                        help='move up and back and pulse suction (the arm WILL move)')
    parser.add_argument('--yes', action='store_true', help='do not ask before moving')
    parser.add_argument('--up-m', type=float, default=0.02, help='height of the test move')
    parser.add_argument('--speed-m-s', type=float, default=0.02, help='test move speed')
    parser.add_argument('--pulse-s', type=float, default=0.5, help='suction pulse length')
    return parser


def _fmt(pose: np.ndarray) -> str:
    return '[' + ', '.join(f'{v:.4f}' for v in pose) + ']'


def main(argv: list[str] | None = None) -> int:
    """Run the check; 0 when everything asked for worked, 1 on a robot error, 2 on config."""
    args = _parser().parse_args(argv)
    try:
        setup = load_robot_config(args.config)
    except ConfigError as error:
        print(f'config: {error}', file=sys.stderr)
        return 2
    driver = replace(setup.driver, backend='ur_rtde', ip=args.ip or setup.driver.ip,
                     dry_run=not args.enable_motion)
    safety = setup.safety
    print(f'config {args.config}: workspace {safety.workspace_min_m} .. '
          f'{safety.workspace_max_m} m, table z {safety.table_z_m} m '
          f'(+{safety.min_height_above_table_m} m), caps {safety.max_speed_m_s} m/s '
          f'{safety.max_accel_m_s2} m/s^2, tilt {safety.max_tool_tilt_deg} deg')
    print(f'suction: {driver.suction_output} DO{driver.suction_output_index}; vacuum: '
          f'{driver.vacuum_input} input {driver.vacuum_input_index}')
    if not setup.hand_eye.calibrated:
        print('hand-eye: PLACEHOLDER (hand_eye.calibrated is false); live picks are refused')
    robot = UrRtdeRobot(driver, safety)
    try:
        mode = 'motion ENABLED' if args.enable_motion else 'read only'
        print(f'connecting to {driver.ip} ({mode})')
        robot.connect()
        if args.enable_motion:  # the control interface is open: connect checked the cell
            print(f"cell ({driver.cell_check}): the controller's TCP and payload match "
                  f'robot.tcp_offset {list(driver.tcp_offset)} and robot.payload_kg '
                  f'{driver.payload_kg}; watchdog {driver.watchdog_hz} Hz'
                  if driver.cell_check != 'off' else 'cell: not checked (cell_check off)')
        else:
            print('cell: the TCP offset and payload are checked when motion is enabled (the '
                  'control interface reads them)')
        pose = robot.tcp_pose()
        print(f'TCP pose: {_fmt(pose)}')
        try:
            check_pose(pose, safety, 'current TCP pose')
            print('TCP pose: inside the safety envelope')
        except SafetyError as error:
            print(f'TCP pose: OUTSIDE the envelope: {error}')
        print(f'vacuum: {"sealed" if robot.vacuum_ok() else "not sealed"}')
        print(f'protective or emergency stop: {robot.protective_stopped()}')
        if not args.enable_motion:
            print('motion not enabled: pass --enable-motion to move up and back and pulse '
                  'suction')
            return 0
        return _motion(robot, pose, args)
    except RobotError as error:
        print(f'robot: {error}', file=sys.stderr)
        return 1
    finally:
        if robot.is_live:
            try:
                robot.suction(False)
            except RobotError as error:
                print(f'SUCTION MAY STILL BE ON: {error}', file=sys.stderr)
        robot.close()


def _motion(robot: UrRtdeRobot, pose: np.ndarray, args: argparse.Namespace) -> int:
    up = pose.copy()
    up[2] += args.up_m
    check_pose(pose, robot.safety, 'current TCP pose')
    check_pose(up, robot.safety, 'test move')
    accel = min(0.5, robot.safety.max_accel_m_s2)
    check_motion(args.speed_m_s, accel, robot.safety, 'test move')
    if not args.yes and input(f'move {args.up_m} m up and back, then pulse suction? '
                              '[type yes] ').strip() != 'yes':
        print('not confirmed; nothing moved')
        return 0
    robot.move_linear(up, args.speed_m_s, accel)
    print(f'up: {_fmt(robot.tcp_pose())}')
    robot.move_linear(pose, args.speed_m_s, accel)
    print(f'back: {_fmt(robot.tcp_pose())}')
    robot.suction(True)
    robot.clock.sleep(args.pulse_s)
    print(f'suction on {args.pulse_s} s: vacuum {"sealed" if robot.vacuum_ok() else "not sealed"}')
    robot.suction(False)
    print('suction off')
    return 0


if __name__ == '__main__':
    sys.exit(main())
