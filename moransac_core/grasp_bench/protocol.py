"""
The rounds of the simulated grasp benchmark, after the paper's rules (Sec. IV-D).

A round (:func:`run_round`) starts from the round's scene (``scenes.round_scene``) and
repeats, from the same wrist-camera observe pose:

1. render the scene (sensor noise on), with the render generator
   ``np.random.default_rng([seed, round, attempt])``: every method sees the same initial
   scene and the same noise seed sequence;
2. ask the picker for a target; no target is a failed attempt on no object;
3. judge the seal from ground truth (``cup.SealJudge``, identical for every method);
4. sealed: a success; the object is lifted away (cleared) and what rested on it settles
   (``settle.remove_and_settle``);
5. not sealed: a failed attempt on the object under the cup; an object's second failed
   attempt has it removed by hand (not cleared). Since a success removes the object, its
   attempts are always consecutive failures, which is the paper's "cannot grasp an object
   twice consecutively";
6. a failed attempt on no object (the cup on the table or on nothing, or no target at all):
   two such in a row have the topmost remaining object (highest bounding-box top) removed by
   hand, so a round always ends.

The round ends when the table is clear. By these rules every object takes at most two
attempts and every other attempt on no object is followed by one on an object, so a round
of n objects has at most about 6 n attempts; ``max_attempts_per_object`` (a safety cap, n
times it) never binds with the defaults.

Success rate = successes / attempts; clearance rate = cleared / objects. Attempts and
objects split into Plane (boxes) and Curved (cans) by the object under the cup, as in the
paper's Table II; attempts on no object count in Overall only.
"""

from __future__ import annotations

import math
import time
from collections import Counter, OrderedDict
from collections.abc import Callable, Hashable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from moransac_core.config_checks import fail, is_int
from moransac_core.grasp_bench.cup import CupConfig, SealJudge, SealVerdict
from moransac_core.grasp_bench.pickers import Picker
from moransac_core.grasp_bench.scenes import BenchSceneConfig, round_scene
from moransac_core.grasp_bench.settle import remove_and_settle, top_height_m
from moransac_core.io.frames import Frame
from moransac_core.synthetic.config import SyntheticConfig
from moransac_core.synthetic.scene import Scene

__all__ = [
    'GROUPS', 'Attempt', 'BenchReport', 'BenchRow', 'FrameCache', 'ProtocolConfig', 'RoundOutcome',
    'RowResult', 'group_of', 'run_benchmark', 'run_round', 'scene_fingerprint',
]

GROUPS = ('plane', 'curved')
"""Object groups of Table II: boxes are ``plane``, cans (and any other kind) ``curved``."""


def group_of(kind: str) -> str:
    """``'plane'`` for boxes, ``'curved'`` for every other object kind."""
    return 'plane' if kind == 'box' else 'curved'


def _default_synthetic() -> SyntheticConfig:
    return SyntheticConfig(kind='mixed', wall_probability=0.0)


@dataclass(frozen=True)
class ProtocolConfig:
    """
    Everything that defines a benchmark run except the pickers.

    Attributes
    ----------
    rounds : rounds per method (the paper: 10).
    seed : series seed; round r's scene comes from ``[seed, r]``.
    scene : what a round's scene holds and the observe pose.
    synthetic : image size, intrinsics and the sensor model (noise on by default).
    cup : the seal judge's cup.
    failures_before_hand_removal : failed attempts on an object before it is removed by hand.
    empty_picks_before_hand_removal : failed attempts on no object in a row before the topmost
        object is removed by hand.
    max_attempts_per_object : safety cap on a round's attempts, per object of the round.

    """

    rounds: int = 10
    seed: int = 0
    scene: BenchSceneConfig = field(default_factory=BenchSceneConfig)
    synthetic: SyntheticConfig = field(default_factory=_default_synthetic)
    cup: CupConfig = field(default_factory=CupConfig)
    failures_before_hand_removal: int = 2
    empty_picks_before_hand_removal: int = 2
    max_attempts_per_object: int = 8

    def __post_init__(self) -> None:
        if not (is_int(self.rounds) and 1 <= self.rounds <= 10000):
            fail(self, 'rounds', 'an int in [1, 10000]')
        if not (is_int(self.seed) and self.seed >= 0):
            fail(self, 'seed', 'an int >= 0')
        for name in ('failures_before_hand_removal', 'empty_picks_before_hand_removal',
                     'max_attempts_per_object'):
            if not (is_int(getattr(self, name)) and 1 <= getattr(self, name) <= 100):
                fail(self, name, 'an int in [1, 100]')
        for name, kind in (('scene', BenchSceneConfig), ('synthetic', SyntheticConfig),
                           ('cup', CupConfig)):
            if not isinstance(getattr(self, name), kind):
                fail(self, name, f'a {kind.__name__}')


@dataclass(frozen=True)
class Attempt:
    """
    One pick attempt.

    Attributes
    ----------
    round, attempt : where it happened (attempt counts from 0 within the round).
    object_id : the object under the cup, 0 for none.
    group : ``'plane'``, ``'curved'`` or ``'none'``.
    sealed : the judge's verdict.
    reason : the judge's reason, or ``'no target: ...'`` with the picker's.
    removed_by_hand : objects removed by hand after this attempt.
    seconds : the picker's wall time.
    angle_deg, deviation_m : from the judge (NaN when not measured).

    """

    round: int
    attempt: int
    object_id: int
    group: str
    sealed: bool
    reason: str
    removed_by_hand: tuple[int, ...] = ()
    seconds: float = 0.0
    angle_deg: float = math.nan
    deviation_m: float = math.nan


@dataclass
class RoundOutcome:
    """
    One round of one picker.

    Attributes
    ----------
    round : the round index.
    objects : object id -> group, for every object of the round's scene.
    cleared : ids lifted away by a seal, in order.
    by_hand : ids removed by hand, in order.
    attempts : every attempt, in order.
    capped : True when the safety cap ended the round (objects were left on the table).

    """

    round: int
    objects: dict[int, str]
    cleared: list[int] = field(default_factory=list)
    by_hand: list[int] = field(default_factory=list)
    attempts: list[Attempt] = field(default_factory=list)
    capped: bool = False


@dataclass(frozen=True)
class BenchRow:
    """A row of the tables: a method, its strategy ('' when it has none) and its picker."""

    method: str
    strategy: str
    picker: Picker

    @property
    def name(self) -> str:
        return f'{self.method} / {self.strategy}' if self.strategy else self.method


@dataclass
class RowResult:
    """Every round of one row."""

    method: str
    strategy: str
    rounds: list[RoundOutcome] = field(default_factory=list)

    @property
    def name(self) -> str:
        return f'{self.method} / {self.strategy}' if self.strategy else self.method

    def counts(self) -> dict[str, dict[str, int]]:
        """Per group and ``'overall'``: successes, attempts, cleared, objects."""
        out = {g: dict(successes=0, attempts=0, cleared=0, objects=0)
               for g in (*GROUPS, 'overall')}
        for outcome in self.rounds:
            for object_id, group in outcome.objects.items():
                out[group]['objects'] += 1
                out[group]['cleared'] += int(object_id in outcome.cleared)
            for attempt in outcome.attempts:
                for g in (attempt.group, 'overall'):
                    if g in out:
                        out[g]['attempts'] += 1
                        out[g]['successes'] += int(attempt.sealed)
        out['overall']['objects'] = sum(out[g]['objects'] for g in GROUPS)
        out['overall']['cleared'] = sum(out[g]['cleared'] for g in GROUPS)
        return out

    def reasons(self) -> dict[str, int]:
        """How often each verdict reason occurred (failures and seals)."""
        tally = Counter(a.reason.split(':')[0] if a.reason.startswith('no target') else a.reason
                        for o in self.rounds for a in o.attempts)
        return dict(sorted(tally.items(), key=lambda kv: (-kv[1], kv[0])))

    def to_json(self) -> dict[str, Any]:
        return {
            'method': self.method, 'strategy': self.strategy, 'counts': self.counts(),
            'reasons': self.reasons(),
            'pick_seconds': sum(a.seconds for o in self.rounds for a in o.attempts),
            'rounds': [{
                'round': o.round, 'objects': {str(k): v for k, v in o.objects.items()},
                'cleared': o.cleared, 'by_hand': o.by_hand, 'capped': o.capped,
                'attempts': [{k: (None if isinstance(v, float) and math.isnan(v) else v)
                              for k, v in asdict(a).items()} for a in o.attempts],
            } for o in self.rounds],
        }


class FrameCache:
    """
    Rendered frames of recent scene states, shared by the rows of a round.

    The key is ``(round, attempt, scene fingerprint)``: the render generator depends on the
    round and attempt only, so an equal key means an identical frame.
    """

    def __init__(self, size: int = 12) -> None:
        self.size = size
        self._frames: OrderedDict[Hashable, Frame] = OrderedDict()
        self.render_seconds = 0.0

    def get(self, key: Hashable, render: Callable[[], Frame]) -> Frame:
        if key in self._frames:
            self._frames.move_to_end(key)
            return self._frames[key]
        start = time.perf_counter()
        frame = render()
        self.render_seconds += time.perf_counter() - start
        self._frames[key] = frame
        while len(self._frames) > self.size:
            self._frames.popitem(last=False)
        return frame


def scene_fingerprint(scene: Scene) -> tuple[Any, ...]:
    """Return a hashable summary of the scene state: every remaining object's id and pose."""
    return tuple((o.object_id, o.T_world_obj.tobytes()) for o in scene.objects)


def _topmost(scene: Scene) -> int:
    return max(scene.objects, key=lambda o: (top_height_m(o), -o.object_id)).object_id


def run_round(picker: Picker, scene: Scene, T_world_cam: np.ndarray, round_index: int,
              config: ProtocolConfig, frames: FrameCache | None = None) -> RoundOutcome:
    """Play one round with ``picker`` from ``scene`` (see the module docstring)."""
    from moransac_core.synthetic.camera import intrinsics
    from moransac_core.synthetic.render import render_frame

    frames = frames if frames is not None else FrameCache()
    K = intrinsics(config.synthetic)
    R, t = T_world_cam[:3, :3], T_world_cam[:3, 3]
    groups = {o.object_id: group_of(o.kind) for o in scene.objects}
    outcome = RoundOutcome(round_index, groups)
    failures: Counter[int] = Counter()
    empty_streak = 0
    cap = config.max_attempts_per_object * max(len(groups), 1)
    state = scene
    for attempt in range(cap):
        if not state.objects:
            break
        key = (round_index, attempt, scene_fingerprint(state))
        current = state

        def render(current: Scene = current, attempt: int = attempt) -> Frame:
            rng = np.random.default_rng([config.seed, round_index, attempt])
            return render_frame(current, T_world_cam, K, rng, config.synthetic)

        frame = frames.get(key, render)
        result = picker(frame, key)
        if result.pick is None:
            verdict = SealVerdict(False, f'no target: {result.reason}', 0, 0)
        else:
            point = R @ np.asarray(result.pick.point, float) + t
            approach = -(R @ np.asarray(result.pick.normal, float))
            judge = SealJudge(state, config.cup, config.synthetic.curved_mesh_segments)
            verdict = judge.judge(point, approach)
        by_hand: list[int] = []
        if verdict.sealed:
            outcome.cleared.append(verdict.object_id)
            state = remove_and_settle(state, verdict.object_id)
            empty_streak = 0
        elif verdict.object_id > 0:
            empty_streak = 0
            failures[verdict.object_id] += 1
            if failures[verdict.object_id] >= config.failures_before_hand_removal:
                by_hand.append(verdict.object_id)
        else:
            empty_streak += 1
            if empty_streak >= config.empty_picks_before_hand_removal:
                by_hand.append(_topmost(state))
                empty_streak = 0
        for object_id in by_hand:
            outcome.by_hand.append(object_id)
            state = remove_and_settle(state, object_id)
        outcome.attempts.append(Attempt(
            round_index, attempt, verdict.object_id,
            groups.get(verdict.object_id, 'none') if verdict.object_id else 'none',
            verdict.sealed, verdict.reason, tuple(by_hand), result.seconds, verdict.angle_deg,
            verdict.deviation_m))
    outcome.capped = bool(state.objects)
    return outcome


@dataclass
class BenchReport:
    """The result of :func:`run_benchmark`: the settings, every row, and the wall time."""

    config: ProtocolConfig
    rows: list[RowResult]
    seconds: float = 0.0
    render_seconds: float = 0.0

    def settings(self) -> dict[str, Any]:
        c = self.config
        return {
            'rounds': c.rounds, 'seed': c.seed, 'boxes': c.scene.n_boxes,
            'cylinders': c.scene.n_cylinders, 'cup': asdict(c.cup),
            'image': [c.synthetic.image_width_px, c.synthetic.image_height_px],
            'sensor_noise': c.synthetic.sensor_noise,
            'failures_before_hand_removal': c.failures_before_hand_removal,
            'empty_picks_before_hand_removal': c.empty_picks_before_hand_removal,
        }

    def to_json(self) -> dict[str, Any]:
        return {'settings': self.settings(), 'seconds': self.seconds,
                'render_seconds': self.render_seconds,
                'rows': [row.to_json() for row in self.rows]}


def run_benchmark(rows: Sequence[BenchRow], config: ProtocolConfig = ProtocolConfig(),
                  progress: bool = False) -> BenchReport:
    """
    Play ``config.rounds`` rounds with every row.

    Rounds are outermost, so the rows of a round share its renders.
    """
    start = time.perf_counter()
    results = [RowResult(row.method, row.strategy) for row in rows]
    total = config.rounds * len(rows)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, desc='grasp-bench', unit='round')
    render_seconds = 0.0
    try:
        for round_index in range(config.rounds):
            scene, T_world_cam = round_scene(config.seed, round_index, config.scene,
                                             config.synthetic)
            frames = FrameCache()
            for row, result in zip(rows, results, strict=True):
                if bar is not None:
                    bar.set_postfix_str(f'round {round_index} {row.name}')
                result.rounds.append(run_round(row.picker, scene, T_world_cam, round_index,
                                               config, frames))
                if bar is not None:
                    bar.update(1)
            render_seconds += frames.render_seconds
    finally:
        if bar is not None:
            bar.close()
    return BenchReport(config, results, time.perf_counter() - start, render_seconds)
