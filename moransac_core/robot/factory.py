"""The one place a backend is chosen by configuration, and said so loudly."""

from __future__ import annotations

import logging
import sys

from moransac_core.robot.config import RobotSetup
from moransac_core.robot.interface import Robot

__all__ = ['make_robot']

log = logging.getLogger(__name__)

_RTDE_MODULES = ('rtde_control', 'rtde_receive', 'rtde_io')


def _rtde_replaced() -> bool:
    """
    Return True when this process holds stand-ins for ur_rtde.

    The stand-ins are a test's fake modules in ``sys.modules``: a worker process would import
    the real package instead, so the driver runs here.
    """
    from moransac_core.robot.ur_rtde_robot import _is_compiled

    modules = [sys.modules.get(name) for name in _RTDE_MODULES]
    return any(m is not None and not _is_compiled(m) for m in modules)


def make_robot(setup: RobotSetup | None = None) -> Robot:
    """
    Return the backend ``setup.driver.backend`` names, not yet connected.

    ``'sim'`` gives a :class:`~moransac_core.robot.sim.SimRobot` starting at the observe pose;
    ``'ur_rtde'`` a :class:`~moransac_core.robot.process_robot.ProcessRobot`, ur_rtde in a
    worker process that may freeze or crash without taking this one along, or with
    ``isolate_driver`` false (or fake ur_rtde modules loaded, as in tests) a
    :class:`~moransac_core.robot.ur_rtde_robot.UrRtdeRobot` in this process (ur_rtde itself is
    imported at connect). All check moves against ``setup.safety``.
    """
    setup = setup if setup is not None else RobotSetup()
    driver = setup.driver
    if driver.backend == 'sim':
        from moransac_core.robot.sim import SimRobot

        log.warning('robot backend: SimRobot (simulated arm, no hardware is commanded)')
        return SimRobot(setup.safety, start_pose=setup.pick.observe_pose,
                        connect_timeout_s=driver.connect_timeout_s)
    mode = ('DRY RUN (poses read, nothing moves)' if driver.dry_run
            else 'MOTION ENABLED (dry_run is false)')
    if driver.isolate_driver and not _rtde_replaced():
        from moransac_core.robot.process_robot import ProcessRobot

        log.warning('robot backend: UrRtdeRobot at %s in a worker process, %s', driver.ip,
                    mode)
        return ProcessRobot(driver, setup.safety)
    from moransac_core.robot.ur_rtde_robot import UrRtdeRobot

    where = ('isolate_driver is false' if not driver.isolate_driver
             else 'ur_rtde is replaced by stand-in modules')
    log.warning('robot backend: UrRtdeRobot at %s in this process (%s: a stalled controller '
                'can freeze it, and after a dropped link ur_rtde 1.6 can crash it: its control '
                'interface reconnects from its own receive thread and leaves two threads '
                'reading one socket), %s', driver.ip, where, mode)
    return UrRtdeRobot(driver, setup.safety)
