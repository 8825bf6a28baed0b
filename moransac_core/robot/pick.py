"""
One suction pick with the wrist camera: plan it, check all of it, then run it.

The camera rides on the wrist, so the camera's pose at a capture is
``T_base_cam = T_base_tcp @ T_tcp_cam`` with ``T_base_tcp`` read when the frame was taken and
``T_tcp_cam`` the hand-eye calibration. A target (a point and an approach direction into the
surface, camera frame, e.g. a :class:`~moransac_core.grasp.GraspTarget`) becomes five
waypoints in the base frame:

``pre_grasp``  ``pre_grasp_offset_m`` back from the target along the approach;
``contact``    past the surface along the approach (linear, slow): ``contact_overtravel_m``
               for a vacuum or force contact, which stops at the seal or the push
               (:meth:`~moransac_core.robot.interface.Robot.move_until_contact`), or
               ``push_depth_m`` with ``contact: position``;
``lift``       ``lift_height_m`` straight up from contact;
``place``      the configured place pose;
``observe``    the configured observe pose.

and the sequence is: move pre_grasp, suction on (``contact: vacuum``, the default), move
contact until the seal (or the force, or the waypoint), suction on (the other modes), wait
for vacuum (``vacuum_timeout_s``), move lift, vacuum still there?, move place, vacuum still
there?, suction off, blow-off pulse (``blow_off_s``, when a valve is wired), wait
``release_s``, no seal left? (``release_check``), move observe. The tool's yaw keeps the capture
pose's x axis (least wrist rotation). Every waypoint, the start pose and every speed pass the
safety envelope before the first command, or nothing is sent.

Aborts. Any error after the first command stops the arm, then applies the hold rule: a
part that may be on the cup stays there. While the vacuum sensor reads sealed, or cannot be
read (a frozen driver, a dropped link), suction stays on and the arm stays at rest where it
stopped (:attr:`PickOutcome.held`): dropped mid-transfer, over the clutter, a part is worse
than held. It is let go only at the place pose (:meth:`PickController.place_held` carries it
there, every check as for a pick) or on an operator's request
(:meth:`PickController.release`, where the arm stands). Suction goes off at the abort only
when the sensor reads no seal (nothing held: the cup never sealed, or the part fell off);
when that fails on a lost link it is retried after a reconnect (``release_retries`` times;
a UR keeps its outputs when RTDE drops). After a vacuum failure (a healthy arm, nothing on
the cup) the pick retreats (back out to pre-grasp when it never gripped, then to the
observe pose); after any other error it does not move again. :meth:`PickController.pick`
returns a :class:`PickOutcome` for every :class:`~moransac_core.robot.errors.RobotError`;
other exceptions (bugs, Ctrl-C) get the same clean-up and are raised again.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from moransac_core.geometry.transforms import (
    as_transform,
    matrix_to_pose,
    matrix_to_rotvec,
    rotation_from_approach,
)
from moransac_core.robot.clearance import SceneCloud, check_clearance, obstacles_above_target
from moransac_core.robot.config import RobotSetup
from moransac_core.robot.errors import ReleaseError, RobotError, SafetyError, VacuumError
from moransac_core.robot.interface import Robot
from moransac_core.robot.safety import check_motion, check_path, check_pose

__all__ = ['STAGES', 'PickController', 'PickOutcome', 'PickPlan', 'Waypoint', 'execute_pick',
           'plan_pick', 'plan_place']

log = logging.getLogger(__name__)

#: The stages of a pick, in order; a :class:`PickOutcome` names the last one entered.
STAGES = ('plan', 'pre_grasp', 'contact', 'suction_on', 'vacuum', 'lift', 'place', 'release',
          'observe', 'done')


@dataclass(frozen=True)
class Waypoint:
    """
    One linear move of a pick.

    Attributes
    ----------
    name : ``'pre_grasp'``, ``'contact'``, ``'lift'``, ``'place'`` or ``'observe'``.
    pose : (6,) UR pose of the TCP, base frame.
    speed_m_s, accel_m_s2 : of the move to it.

    """

    name: str
    pose: np.ndarray
    speed_m_s: float
    accel_m_s2: float


@dataclass(frozen=True)
class PickPlan:
    """
    A checked pick, in the base frame.

    Attributes
    ----------
    T_base_cam : (4, 4) the camera's pose at the capture.
    target_base : (3,) the target point.
    approach_base : (3,) unit approach direction, into the surface.
    waypoints : the moves, in order.

    """

    T_base_cam: np.ndarray
    target_base: np.ndarray
    approach_base: np.ndarray
    waypoints: tuple[Waypoint, ...]

    def waypoint(self, name: str) -> Waypoint:
        """Return the waypoint called ``name``."""
        return next(w for w in self.waypoints if w.name == name)


@dataclass(frozen=True)
class PickOutcome:
    """
    How a pick ended.

    Attributes
    ----------
    ok : the object was placed and the arm is back at the observe pose.
    reason : empty when ``ok``; else one line saying what went wrong (and what the clean-up
        could not do).
    stage : the last stage entered (one of :data:`STAGES`; ``'done'`` when ``ok``).
    plan : the checked plan, None when planning refused the target.
    vacuum_seen : vacuum was reached at some point.
    released : suction is known to be off at the end (true when it was never on).
    dry_run : nothing was sent; ``plan`` is what would have run.
    error : the exception behind ``reason``, None when ``ok``.
    held : the abort kept suction on, the arm at rest, because the cup read sealed or could
        not be read: a part may hang on it until :meth:`PickController.place_held` or
        :meth:`PickController.release` (``released`` is then false).

    """

    ok: bool
    reason: str
    stage: str
    plan: PickPlan | None
    vacuum_seen: bool = False
    released: bool = True
    dry_run: bool = False
    error: BaseException | None = None
    held: bool = False


def plan_pick(point_cam: object, approach_cam: object, T_base_tcp_capture: object,
              setup: RobotSetup, scene: SceneCloud | None = None) -> PickPlan:
    """
    Return the checked plan of a pick, or raise SafetyError (nothing is sent either way).

    Parameters
    ----------
    point_cam : (3,) target point in the camera's optical frame at the capture, metres.
    approach_cam : (3,) approach direction in that frame, into the surface.
    T_base_tcp_capture : the TCP pose when the frame was captured, a (6,) UR pose or (4, 4).
    setup : hand-eye, pick and safety configuration.
    scene : the cloud the target was chosen on: when given, no point of it (but the
        target's) may lie in the tool's path on any move
        (:func:`~moransac_core.robot.clearance.check_clearance`).

    """
    pick, safety = setup.pick, setup.safety
    p_cam = np.asarray(point_cam, dtype=float)
    a_cam = np.asarray(approach_cam, dtype=float)
    if p_cam.shape != (3,) or a_cam.shape != (3,) or not (
            np.all(np.isfinite(p_cam)) and np.all(np.isfinite(a_cam))):
        raise SafetyError('target: point and approach must be 3 finite numbers each')
    if np.linalg.norm(a_cam) < 1e-9:
        raise SafetyError('target: the approach direction is zero')
    try:
        T_base_tcp = as_transform(T_base_tcp_capture)
    except ValueError as error:
        raise SafetyError(f'capture pose: {error}') from error
    T_base_cam = T_base_tcp @ setup.hand_eye.T_tcp_cam
    target = T_base_cam[:3, :3] @ p_cam + T_base_cam[:3, 3]
    approach = T_base_cam[:3, :3] @ (a_cam / np.linalg.norm(a_cam))
    rotvec = matrix_to_rotvec(rotation_from_approach(approach, T_base_tcp[:3, 0]))
    up = np.array([0.0, 0.0, 1.0])
    contact = target + _contact_depth(target, approach, setup) * approach

    def pose(position: np.ndarray) -> np.ndarray:
        return np.concatenate([position, rotvec])

    waypoints = (
        Waypoint('pre_grasp', pose(target - pick.pre_grasp_offset_m * approach),
                 pick.move_speed_m_s, pick.accel_m_s2),
        Waypoint('contact', pose(contact), pick.approach_speed_m_s, pick.accel_m_s2),
        Waypoint('lift', pose(contact + pick.lift_height_m * up), pick.lift_speed_m_s,
                 pick.accel_m_s2),
        Waypoint('place', np.array(pick.place_pose), pick.move_speed_m_s, pick.accel_m_s2),
        Waypoint('observe', np.array(pick.observe_pose), pick.move_speed_m_s, pick.accel_m_s2),
    )
    obstacles = (obstacles_above_target(scene, T_base_cam, target, approach, safety)
                 if scene is not None else None)
    previous, tcp = matrix_to_pose(T_base_tcp), setup.driver.tcp_offset
    for waypoint in waypoints:
        check_pose(waypoint.pose, safety, waypoint.name, tcp)
        check_motion(waypoint.speed_m_s, waypoint.accel_m_s2, safety, waypoint.name)
        # Along the move too: the tool turning on the way can tilt further, or bring its
        # rim or body lower, or leave the arm's reach, than at either end.
        check_path(previous, waypoint.pose, safety, waypoint.name, tcp)
        if obstacles is not None:
            check_clearance(previous, waypoint.pose, obstacles, safety, waypoint.name)
        previous = waypoint.pose
    return PickPlan(T_base_cam, target, approach, waypoints)


def plan_place(T_base_tcp_now: object, setup: RobotSetup) -> PickPlan:
    """
    Return the checked plan that carries a held part from where the arm stands to the place pose.

    The moves: ``lift`` straight up to the place pose's height when the TCP is below it (out of
    the clutter before crossing it), ``place``, then ``observe`` after the release; each passes
    the same checks as a pick's (pose, speed, path). No scene clearance: the last cloud was
    taken before the abort, of a table the part has since left. ``target_base`` is where the
    TCP stands, the approach straight down.
    """
    pick, safety = setup.pick, setup.safety
    try:
        T_base_tcp = as_transform(T_base_tcp_now)
    except ValueError as error:
        raise SafetyError(f'TCP pose: {error}') from error
    now = matrix_to_pose(T_base_tcp)
    place = np.array(pick.place_pose, dtype=float)
    waypoints = []
    if now[2] < place[2] - 1e-4:
        lift = now.copy()
        lift[2] = place[2]
        waypoints.append(Waypoint('lift', lift, pick.lift_speed_m_s, pick.accel_m_s2))
    waypoints += [Waypoint('place', place, pick.move_speed_m_s, pick.accel_m_s2),
                  Waypoint('observe', np.array(pick.observe_pose, dtype=float),
                           pick.move_speed_m_s, pick.accel_m_s2)]
    tcp = setup.driver.tcp_offset
    check_pose(now, safety, 'start', tcp)
    previous = now
    for waypoint in waypoints:
        check_pose(waypoint.pose, safety, waypoint.name, tcp)
        check_motion(waypoint.speed_m_s, waypoint.accel_m_s2, safety, waypoint.name)
        check_path(previous, waypoint.pose, safety, waypoint.name, tcp)
        previous = waypoint.pose
    return PickPlan(T_base_tcp @ setup.hand_eye.T_tcp_cam, now[:3].copy(),
                    np.array([0.0, 0.0, -1.0]), tuple(waypoints))


def _contact_depth(target: np.ndarray, approach: np.ndarray, setup: RobotSetup) -> float:
    """
    Return how far past the estimated surface the approach's waypoint lies.

    That is ``push_depth_m`` for ``'position'``; else ``contact_overtravel_m``, shortened
    where the floor is nearer (but never below ``push_depth_m``: what the floor then refuses,
    it refuses in every mode).
    """
    pick, safety = setup.pick, setup.safety
    if pick.contact == 'position':
        return pick.push_depth_m
    depth = pick.contact_overtravel_m
    down = -float(approach[2])
    if down > 1e-9:
        floor = safety.table_z_m + safety.min_height_above_table_m
        depth = min(depth, (float(target[2]) - floor) / down)
    return max(depth, pick.push_depth_m)


class PickController:
    """
    Runs picks on one robot with one setup.

    Parameters
    ----------
    robot : a connected backend.
    setup : the configuration.
    dry_run : plan and check, send nothing; defaults to ``setup.driver.dry_run``.

    """

    def __init__(self, robot: Robot, setup: RobotSetup, dry_run: bool | None = None) -> None:
        self.robot = robot
        self.setup = setup
        self.dry_run = setup.driver.dry_run if dry_run is None else bool(dry_run)

    def observe(self) -> np.ndarray:
        """Move to the observe pose (not in dry run) and return the TCP pose to capture at."""
        pick = self.setup.pick
        check_pose(pick.observe_pose, self.setup.safety, 'observe')
        if not self.dry_run:
            check_path(self.robot.tcp_pose(), pick.observe_pose, self.setup.safety, 'observe',
                       self.setup.driver.tcp_offset)
            self.robot.move_linear(pick.observe_pose, pick.move_speed_m_s, pick.accel_m_s2)
        return self.robot.tcp_pose()

    def pick(self, point_cam: object, approach_cam: object, T_base_tcp_capture: object,
             scene: SceneCloud | None = None) -> PickOutcome:
        """
        Plan, check and run one pick; an abort applies the hold rule (module docstring).

        See the module docstring; ``scene`` as :func:`plan_pick` takes it.
        """
        try:
            plan = plan_pick(point_cam, approach_cam, T_base_tcp_capture, self.setup, scene)
            self._check_start(T_base_tcp_capture)
        except SafetyError as error:
            log.warning('pick refused before any command: %s', error)
            return PickOutcome(False, str(error), 'plan', None, error=error,
                               dry_run=self.dry_run)
        if self.dry_run:
            log.info('dry run: pick planned, nothing sent: %s',
                     ', '.join(f'{w.name} {np.round(w.pose[:3], 3).tolist()}'
                               for w in plan.waypoints))
            return PickOutcome(True, '', 'plan', plan, dry_run=True)
        return _Run(self.robot, self.setup, plan).execute()

    def place_held(self) -> PickOutcome:
        """
        Carry a part held after an abort to the place pose, release it there, go to observe.

        Refused before any command (an outcome at stage ``'plan'``) when the plan fails a check
        (:func:`plan_place`) or the cup reads no seal (nothing to carry: :meth:`release`
        switches suction off). The carry runs as a pick's second half: the seal watched on
        every move, the release and its check at the place pose, the same hold rule on abort.
        """
        try:
            now = self.robot.tcp_pose()
            plan = plan_place(now, self.setup)
            sealed = self.dry_run or self.robot.vacuum_ok()
        except SafetyError as error:
            log.warning('place refused before any command: %s', error)
            return PickOutcome(False, str(error), 'plan', None, error=error,
                               dry_run=self.dry_run, released=False, held=True)
        except RobotError as error:
            reason = f'place refused before any command: cannot read the arm: {error}'
            log.warning('%s', reason)
            return PickOutcome(False, reason, 'plan', None, error=error,
                               dry_run=self.dry_run, released=False, held=True)
        if not sealed:
            reason = ('place refused: the cup reads no seal, nothing is held to carry '
                      '(release switches suction off)')
            return PickOutcome(False, reason, 'plan', None, dry_run=self.dry_run,
                               released=False)
        if self.dry_run:
            log.info('dry run: place planned, nothing sent: %s',
                     ', '.join(f'{w.name} {np.round(w.pose[:3], 3).tolist()}'
                               for w in plan.waypoints))
            return PickOutcome(True, '', 'plan', plan, dry_run=True)
        run = _Run(self.robot, self.setup, plan)
        run.suction_maybe_on = run.vacuum_seen = True
        run.payload_raised = self.setup.driver.object_mass_kg > 0  # set so at the seal
        return run.execute(grip=False)

    def release(self) -> None:
        """
        Let go where the arm stands, on an operator's request: suction off, blow-off pulse.

        Nothing is checked: the operator has judged the spot. Not in dry run (the robot
        withholds the outputs). Raises RobotError when an output cannot be switched.
        """
        robot = self.robot
        try:
            robot.watch_vacuum(False)
        except RobotError as error:  # the watch matters to moves only; the output does not
            log.warning('watch_vacuum(False) before the release: %s', error)
        robot.suction(False)
        if self.setup.driver.blow_off_output_index >= 0:
            robot.blow_off(True)
            try:
                robot.clock.sleep(self.setup.pick.blow_off_s)
            finally:
                robot.blow_off(False)

    def _check_start(self, T_base_tcp_capture: object) -> None:
        """Refuse when the hand-eye is a placeholder on a live arm or the arm moved since."""
        if self.dry_run:
            return
        if self.robot.is_live and not self.setup.hand_eye.calibrated:
            raise SafetyError('hand_eye.calibrated is false: calibrate T_tcp_cam before a '
                              'live pick')
        try:
            now = self.robot.tcp_pose()
        except RobotError as error:
            raise SafetyError(f'cannot read the TCP pose before the pick: {error}') from error
        check_pose(now, self.setup.safety, 'start')
        capture = as_transform(T_base_tcp_capture)
        drift = float(np.linalg.norm(now[:3] - capture[:3, 3]))
        limit = self.setup.pick.max_capture_drift_m
        if drift > limit:
            raise SafetyError(f'start: the TCP moved {drift:.4f} m since the capture (limit '
                              f'{limit} m); capture again')


class _Run:
    """The state of one pick while it runs."""

    def __init__(self, robot: Robot, setup: RobotSetup, plan: PickPlan) -> None:
        self.robot, self.setup, self.plan = robot, setup, plan
        self.stage = 'plan'
        self.suction_maybe_on = False
        self.vacuum_seen = False
        self.contact_found: bool | None = None  # the approach stopped at a contact
        self.blowing = False  # the blow-off valve may be open
        self.payload_raised = False  # the payload counts a held object

    def _move(self, name: str) -> None:
        self.stage = name
        waypoint = self.plan.waypoint(name)
        self.robot.move_linear(waypoint.pose, waypoint.speed_m_s, waypoint.accel_m_s2)

    def _wait_vacuum(self) -> None:
        pick, clock = self.setup.pick, self.robot.clock
        deadline = clock.now() + pick.vacuum_timeout_s
        while not self.robot.vacuum_ok():
            if clock.now() >= deadline:
                raise VacuumError(f'vacuum not reached within {pick.vacuum_timeout_s} s at '
                                  'contact')
            clock.sleep(pick.vacuum_poll_s)
        self.vacuum_seen = True

    def _still_held(self, during: str) -> None:
        if not self.robot.vacuum_ok():
            raise VacuumError(f'vacuum lost during {during}')

    def execute(self, grip: bool = True) -> PickOutcome:
        """Run the plan (``grip`` false: carry a part already held, from the lift on)."""
        try:
            if grip:
                self._grip()
            self._carry_and_release()
        except RobotError as error:
            return self._abort(error)
        except BaseException as error:
            self._abort(error)
            raise
        return PickOutcome(True, '', 'done', self.plan, vacuum_seen=self.vacuum_seen)

    def _grip(self) -> None:
        robot, pick = self.robot, self.setup.pick
        self._move('pre_grasp')
        if pick.contact == 'vacuum':  # on before the approach: the seal stops it
            self.stage = 'suction_on'
            self.suction_maybe_on = True
            robot.suction(True)
        if pick.contact == 'position':
            self._move('contact')
        else:
            self.stage = 'contact'
            waypoint = self.plan.waypoint('contact')
            self.contact_found = robot.move_until_contact(
                waypoint.pose, waypoint.speed_m_s, waypoint.accel_m_s2, pick.contact,
                pick.contact_force_n)
        if pick.contact != 'vacuum':
            self.stage = 'suction_on'
            self.suction_maybe_on = True
            robot.suction(True)
        self.stage = 'vacuum'
        self._wait_vacuum()
        self._carrying(True)

    def _carrying(self, held: bool) -> None:
        """Set the payload to the tool plus the object (held) or the tool alone."""
        driver = self.setup.driver
        mass = driver.object_mass_kg
        if mass <= 0:
            return
        tool_kg, tool_cog = driver.payload_kg, np.asarray(driver.payload_cog_m, dtype=float)
        if not held:
            self.robot.set_payload(tool_kg, tool_cog.tolist())
            self.payload_raised = False
            return
        # The object hangs at the cup's tip (the TCP, in the flange frame).
        tip = np.asarray(driver.tcp_offset[:3], dtype=float)
        cog = (tool_kg * tool_cog + mass * tip) / (tool_kg + mass)
        self.robot.set_payload(tool_kg + mass, cog.tolist())
        self.payload_raised = True

    def _carry_and_release(self) -> None:
        robot, pick = self.robot, self.setup.pick
        # Held: every move now watches the seal (a lost object stops the arm mid-move);
        # the checks after each move stay for backends that look only at its end.
        robot.watch_vacuum(True)
        if any(w.name == 'lift' for w in self.plan.waypoints):
            self._move('lift')
            self._still_held('lift')
        self._move('place')
        self._still_held('the move to the place pose')
        self.stage = 'release'
        robot.watch_vacuum(False)
        robot.suction(False)
        self.suction_maybe_on = False
        self._carrying(False)
        if self.setup.driver.blow_off_output_index >= 0:
            self.blowing = True
            robot.blow_off(True)
            robot.clock.sleep(pick.blow_off_s)
            robot.blow_off(False)
            self.blowing = False
        robot.clock.sleep(pick.release_s)
        # (A robot in dry run switched nothing: its sensor says nothing of the release.)
        if pick.release_check and not getattr(robot, 'dry_run', False) and \
                robot.vacuum_ok():
            raise ReleaseError('the vacuum still reads sealed after the release: the '
                               'object hangs on the cup; the arm stays at the place pose '
                               'for a person to take it off')
        self._move('observe')

    def _stop(self, notes: list[str]) -> bool:
        """
        Bring the arm to rest; True when a stop was sent.

        When the link is lost (the stop cannot reach the controller), reconnect and stop
        (``release_retries`` times): a fresh control script also ends the move in progress,
        so a held part is not carried on to the end of an unwatched move.
        """
        try:
            self.robot.stop()
            return True
        except RobotError as failure:
            last = failure
        if self.robot.is_connected:
            notes.append(f'stop failed ({last})')
            return False
        for _ in range(self.setup.pick.release_retries):
            try:
                self.robot.reconnect()
                self.robot.stop()
                return True
            except RobotError as failure:
                last = failure
        notes.append(f'stop failed ({last})')
        return False

    def _seal(self, error: BaseException) -> tuple[bool | None, str]:
        """
        Return whether a part may be on the cup after an abort: (sealed, why).

        ``sealed`` is True (the sensor reads sealed), False (nothing held: it reads no seal, or
        the abort is a vacuum failure, which found none) or None (unreadable).
        """
        if isinstance(error, VacuumError):
            return False, 'no seal'
        try:
            return (True, 'the cup reads sealed') if self.robot.vacuum_ok() else (False,
                                                                                 'no seal')
        except BaseException as failure:  # a dead link, or a second Ctrl-C: unknown
            return None, f'the seal cannot be read ({type(failure).__name__}: {failure})'

    def _abort(self, error: BaseException) -> PickOutcome:
        """Stop, hold or release, maybe retreat; return the outcome saying what happened."""
        stage, notes = self.stage, list[str]()
        log.error('pick aborted at %s: %s', stage, error)
        stopped = self._stop(notes)
        try:  # the retreat below must not stop at the released object's lost seal
            self.robot.watch_vacuum(False)
        except RobotError as failure:
            log.warning('watch_vacuum(False) after the abort: %s', failure)
        if self.blowing:
            try:
                self.robot.blow_off(False)
            except RobotError as failure:
                notes.append(f'blow-off off failed ({failure})')
        held = False
        if self.suction_maybe_on:
            sealed, why = self._seal(error)
            held = sealed is not False
            if held:  # the hold rule: a part that may be on the cup stays there
                rest = 'the arm at rest' if stopped else 'the arm NOT known to be at rest'
                notes.append(f'suction kept on, {rest} ({why}): the part stays held until it '
                             'is placed (place) or released (release)')
                log.warning('abort: suction kept on (%s); place or release the part', why)
        released = not self.suction_maybe_on or (not held and self._release(notes))
        if released and self.payload_raised:  # nothing carried any more
            try:
                self._carrying(False)
            except RobotError as failure:
                notes.append(f'the payload could not be set back ({failure})')
        if isinstance(error, VacuumError) and self.setup.pick.retreat_on_vacuum_failure \
                and released:
            retreat = ('pre_grasp', 'observe') if stage == 'vacuum' else ('observe',)
            try:
                for name in retreat:
                    waypoint = self.plan.waypoint(name)
                    speed = (self.setup.pick.approach_speed_m_s if name == 'pre_grasp'
                             else waypoint.speed_m_s)
                    self.robot.move_linear(waypoint.pose, speed, waypoint.accel_m_s2)
            except RobotError as failure:
                notes.append(f'retreat failed ({failure})')
        reason = f'{error}' + ''.join(f'; {note}' for note in notes)
        if not isinstance(error, RobotError):
            reason = f'{type(error).__name__}: {reason}'
        return PickOutcome(False, reason, stage, self.plan, vacuum_seen=self.vacuum_seen,
                           released=released, error=error, held=held)

    def _release(self, notes: list[str]) -> bool:
        """Switch suction off, reconnecting after a lost link; True when it is off."""
        attempts = 1 + self.setup.pick.release_retries
        last: RobotError | None = None
        for attempt in range(attempts):
            try:
                if attempt > 0 or not self.robot.is_connected:
                    self.robot.reconnect()
                self.robot.suction(False)
                return True
            except RobotError as failure:
                last = failure
        notes.append(f'SUCTION MAY STILL BE ON: switching it off failed {attempts} time(s) '
                     f'({last})')
        log.critical('suction may still be on: %s', last)
        return False


def execute_pick(robot: Robot, point_cam: object, approach_cam: object,
                 T_base_tcp_capture: object, setup: RobotSetup,
                 dry_run: bool | None = None, scene: SceneCloud | None = None) -> PickOutcome:
    """Run one pick with a throwaway :class:`PickController` (see :meth:`PickController.pick`)."""
    return PickController(robot, setup, dry_run).pick(point_cam, approach_cam,
                                                      T_base_tcp_capture, scene)
