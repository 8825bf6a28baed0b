"""The one place a backend is chosen by configuration, and said so loudly."""

from __future__ import annotations

import logging

from moransac_core.robot.config import RobotSetup
from moransac_core.robot.interface import Robot

__all__ = ['make_robot']

log = logging.getLogger(__name__)


def make_robot(setup: RobotSetup | None = None) -> Robot:
    """
    Return the backend ``setup.driver.backend`` names, not yet connected.

    ``'sim'`` gives a :class:`~moransac_core.robot.sim.SimRobot` starting at the observe pose;
    ``'ur_rtde'`` a :class:`~moransac_core.robot.ur_rtde_robot.UrRtdeRobot` (ur_rtde itself is
    imported at connect). Both check moves against ``setup.safety``.
    """
    setup = setup if setup is not None else RobotSetup()
    driver = setup.driver
    if driver.backend == 'sim':
        from moransac_core.robot.sim import SimRobot

        log.warning('robot backend: SimRobot (simulated arm, no hardware is commanded)')
        return SimRobot(setup.safety, start_pose=setup.pick.observe_pose,
                        connect_timeout_s=driver.connect_timeout_s)
    from moransac_core.robot.ur_rtde_robot import UrRtdeRobot

    if driver.dry_run:
        log.warning('robot backend: UrRtdeRobot at %s, DRY RUN (poses read, nothing moves)',
                    driver.ip)
    else:
        log.warning('robot backend: UrRtdeRobot at %s, MOTION ENABLED (dry_run is false)',
                    driver.ip)
    return UrRtdeRobot(driver, setup.safety)
