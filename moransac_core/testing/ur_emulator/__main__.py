"""
Run a :class:`~moransac_core.testing.ur_emulator.UrEmulator` by hand, until Ctrl-C.

``python -m moransac_core.testing.ur_emulator`` listens on 127.0.0.1 (RTDE 30004, dashboard 29999,
script 30002/30003); point the grasp_planner at it with ``robot.backend: ur_rtde``,
``robot.ip: 127.0.0.1`` (and ``dry_run: false`` to let the emulated arm move).
"""

from __future__ import annotations

import argparse
import logging
import threading
import time

from moransac_core.testing.ur_emulator.model import VacuumModel
from moransac_core.testing.ur_emulator.server import EmulatorConfig, EmulatorPortError, UrEmulator

__all__ = ['main']


def main(argv: list[str] | None = None) -> int:
    """Parse the options, serve until interrupted; 2 when a port is taken."""
    parser = argparse.ArgumentParser(prog='python -m moransac_core.testing.ur_emulator',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--host', default='127.0.0.1')
    parser.add_argument('--time-scale', type=float, default=1.0,
                        help='emulator seconds per wall second (moves run faster above 1)')
    parser.add_argument('--contact-z', type=float, default=0.06,
                        help='the TCP seals on an object at or below this base z, metres')
    parser.add_argument('--vacuum-never', action='store_true',
                        help='fault: the vacuum sensor never reports a seal')
    parser.add_argument('--vacuum-lost-after', type=float, default=None,
                        help='fault: the seal is lost this many seconds after it was made')
    parser.add_argument('--e-series', action='store_true',
                        help='report controller version 5.11 (ur_rtde then runs at 500 Hz)')
    parser.add_argument('--tcp-offset', type=float, nargs=6, default=None,
                        metavar=('X', 'Y', 'Z', 'RX', 'RY', 'RZ'),
                        help="the TCP offset at start (default: config/robot.yaml's "
                        'robot.tcp_offset; 0 0 0 0 0 0 is the flange)')
    parser.add_argument('--payload', type=float, default=None,
                        help="payload at start, kg (default: config/robot.yaml's)")
    parser.add_argument('--safeguard-reset', choices=('automatic', 'manual'),
                        default='automatic',
                        help='after a safeguard stop: resume at once, or wait for play')
    parser.add_argument('--watchdog-emulator-clock', action='store_true',
                        help='count the RTDE watchdog in emulator seconds, not wall seconds')
    parser.add_argument('--local-mode', action='store_true',
                        help='an e-Series in Local mode: the dashboard refuses play, stop '
                        'and power commands, the script ports run no program')
    parser.add_argument('--local-mode-after', type=float, default=None, metavar='S',
                        help='start in Remote Control, switch to Local mode after S seconds '
                        '(a stand-in for the program the pendant starts in Local mode)')
    parser.add_argument('-v', '--verbose', action='store_true')
    parser.add_argument('--serve-stdio', metavar='CONFIG_JSON', default=None,
                        help=argparse.SUPPRESS)  # EmulatorProcess's child mode
    parser.add_argument('--log-level', type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    level = args.log_level if args.log_level is not None else (
        logging.INFO if args.verbose else logging.WARNING)
    logging.basicConfig(level=level, format='emulator %(asctime)s %(levelname)s %(message)s')
    if args.serve_stdio is not None:
        from moransac_core.testing.ur_emulator.process import config_from_json, serve_stdio

        return serve_stdio(config_from_json(args.serve_stdio))
    vacuum = VacuumModel(contact_z_m=args.contact_z, never=args.vacuum_never,
                         lost_after_s=args.vacuum_lost_after)
    config = EmulatorConfig(host=args.host, time_scale=args.time_scale, vacuum=vacuum,
                            safeguard_reset=args.safeguard_reset,
                            watchdog_clock='emulator' if args.watchdog_emulator_clock
                            else 'wall', remote_control=not args.local_mode)
    if args.payload is not None:
        config.payload_kg = args.payload
    if args.tcp_offset is not None:
        config.tcp_offset = tuple(args.tcp_offset)
    if args.e_series:
        config.controller_version = (5, 11, 1, 108318)
        config.polyscope_version = 'URSoftware 5.11.1.108318 (Dec 06 2021)'
    try:
        emulator = UrEmulator(config)
        emulator.start()
    except EmulatorPortError as error:
        print(error)
        return 2
    print(f'UR emulator on {config.host}: RTDE {config.rtde_port}, dashboard '
          f'{config.dashboard_port}, script {", ".join(map(str, config.script_ports))}; '
          'Ctrl-C to stop')
    if args.local_mode_after is not None:
        timer = threading.Timer(args.local_mode_after, emulator.set_remote_control, (False,))
        timer.daemon = True
        timer.start()
    try:
        while True:
            time.sleep(1.0)
            with emulator.lock:
                pose = [round(v, 4) for v in emulator.state.pose]
            logging.info('tcp %s suction %s vacuum %s', pose, emulator.suction_on,
                         emulator.vacuum)
    except KeyboardInterrupt:
        pass
    finally:
        emulator.stop()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
