"""
The scene of one grasp-benchmark round and the wrist camera's observe pose.

A round holds exactly ``n_boxes`` boxes and ``n_cylinders`` cans on a table, like the paper's
Table II rounds (5 planar, 2 curved objects). Among the boxes there is usually a row of
touching boxes of one height (gaps of 0.5-4 mm, so their tops are coplanar and often share a
colour): that is where a plane-fit method that merges the tops puts the cup across a gap.
The other boxes stand free; sometimes one box is stacked on another, or a can stands on a
box; sometimes a can lies on its side. Sizes follow YCB and grocery items (boxes 4-20 cm a
side, cans of radius 3-5 cm).

The ``'hard'`` mix (``BenchSceneConfig.mix``) puts the cases that split plane-fit methods in
every round: a row of touching equal-height boxes, a pair of identical boxes (one size, one
colour and texture) side by side with a small gap, two upright cans of one height whose caps
are 5-15 mm apart, and a thin box lying flat (a book or a tray, 1-3 cm tall); see
:func:`round_scene` for what is dropped when the object counts are too small.

Everything comes from ``np.random.default_rng([seed, round_index])`` (the ``'hard'`` mix:
``[seed, round_index, 1]``, so the ``'standard'`` draws do not change) and is built with the
generator's own parts (``synthetic.layout`` placement, ``synthetic.scene`` label assignment
and surroundings), so ids, labels and ground truth follow ``moransac_core.synthetic``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import cast

import numpy as np

from moransac_core.config_checks import fail, is_int, is_number
from moransac_core.synthetic.appearance import random_colour, random_texture
from moransac_core.synthetic.camera import intrinsics, orbit_pose
from moransac_core.synthetic.config import SyntheticConfig
from moransac_core.synthetic.layout import (
    Layout,
    find_compact,
    grid_boxes,
    is_upright,
    place_group,
    place_stacked,
)
from moransac_core.synthetic.obb import obb_corners, obb_overlaps
from moransac_core.synthetic.objects import SceneObject, Texture
from moransac_core.synthetic.poses import make_transform, rot_y, rot_z
from moransac_core.synthetic.scene import Scene, _assign_labels, _surroundings

__all__ = ['MIXES', 'BenchSceneConfig', 'observe_pose', 'round_scene', 'scene_from_objects']

MIXES = ('standard', 'hard')
"""Scene mixes of the benchmark: today's rounds, and rounds that hold every hard case."""

_MIX_STREAM = {'standard': (), 'hard': (1,)}  # appended to [seed, round_index]
_ROW_GROUP, _PAIR_GROUP = 1, 2  # group ids of the row and of the identical pair

_EYE_CLEARANCE_M = 0.08  # the camera keeps this far from every object's bounding box
_VIEW_MARGIN_PX = 8  # object bounding boxes must project this far inside the image
_REGION_HALF_M = np.array([0.2, 0.15])  # where the clutter is packed, around the focus


def _check_range(owner: object, name: str, lo_min: float, hi_max: float) -> None:
    value = getattr(owner, name)
    ok = (isinstance(value, tuple) and len(value) == 2 and all(is_number(v) for v in value)
          and lo_min <= value[0] <= value[1] <= hi_max)
    if not ok:
        fail(owner, name, f'a (lo, hi) tuple with {lo_min} <= lo <= hi <= {hi_max}')


def _check_probability(owner: object, name: str) -> None:
    value = getattr(owner, name)
    if not (is_number(value) and 0.0 <= value <= 1.0):
        fail(owner, name, 'a number in [0, 1]')


@dataclass(frozen=True)
class BenchSceneConfig:
    """
    What a round's scene holds and where the wrist camera observes it from.

    Attributes
    ----------
    n_boxes, n_cylinders : objects per round (the paper: 5 planar, 2 curved).
    box_edge_m : free box edges, log-uniform (YCB and grocery boxes: 4-20 cm).
    flat_box_probability : chance that a free box is flat (a pack or a book).
    row_probability : chance of a row of touching equal-height boxes (needs 2 boxes).
    row_length : (min, max) boxes in a row.
    row_box_edge_m : widths and the common depth of row boxes, log-uniform.
    row_height_m : the row's common height.
    row_gap_m : gaps between neighbouring boxes of a row (touching: 0.5-4 mm).
    same_colour_row_probability : chance that all boxes of the row share colour and texture.
    cylinder_radius_m, cylinder_height_m : cans (YCB soup, coffee, chips cans).
    lying_cylinder_probability : chance that one can lies on its side (at most one does).
    stacked_box_probability : chance that one free box stands on another box.
    can_on_box_probability : chance that one can stands on a box.
    clearance_m : gap left when an object is slid towards the clutter (compact packing).
    camera_distance_m : eye to the look-at point.
    camera_tilt_deg : optical axis from straight down.
    camera_roll_deg_max : roll jitter about the optical axis, +-.
    mix : ``'standard'`` (the rounds above) or ``'hard'`` (every round holds a row, an
        identical pair, a can pair and a flat box; see :func:`round_scene`).
    pair_gap_m : gap between the two boxes of the identical pair (hard mix).
    can_cap_gap_m : gap between the caps of the can pair (hard mix).
    flat_box_edge_m, flat_box_height_m : the flat box's footprint edges (log-uniform) and
        height (hard mix).

    """

    n_boxes: int = 5
    n_cylinders: int = 2
    box_edge_m: tuple[float, float] = (0.04, 0.20)
    flat_box_probability: float = 0.2
    row_probability: float = 0.85
    row_length: tuple[int, int] = (2, 3)
    row_box_edge_m: tuple[float, float] = (0.05, 0.15)
    row_height_m: tuple[float, float] = (0.04, 0.15)
    row_gap_m: tuple[float, float] = (0.0005, 0.004)
    same_colour_row_probability: float = 0.6
    cylinder_radius_m: tuple[float, float] = (0.03, 0.05)
    cylinder_height_m: tuple[float, float] = (0.06, 0.18)
    lying_cylinder_probability: float = 0.2
    stacked_box_probability: float = 0.2
    can_on_box_probability: float = 0.15
    clearance_m: tuple[float, float] = (0.01, 0.04)
    camera_distance_m: tuple[float, float] = (0.45, 0.65)
    camera_tilt_deg: tuple[float, float] = (0.0, 25.0)
    camera_roll_deg_max: float = 5.0
    mix: str = 'standard'
    pair_gap_m: tuple[float, float] = (0.003, 0.015)
    can_cap_gap_m: tuple[float, float] = (0.005, 0.015)
    flat_box_edge_m: tuple[float, float] = (0.12, 0.24)
    flat_box_height_m: tuple[float, float] = (0.01, 0.03)

    def __post_init__(self) -> None:
        if self.mix not in MIXES:
            fail(self, 'mix', f'one of {", ".join(MIXES)}')
        for name in ('n_boxes', 'n_cylinders'):
            if not (is_int(getattr(self, name)) and 0 <= getattr(self, name) <= 30):
                fail(self, name, 'an int in [0, 30]')
        if self.n_boxes + self.n_cylinders < 1:
            fail(self, 'n_boxes', 'at least 1 together with n_cylinders')
        lengths = self.row_length
        if not (isinstance(lengths, tuple) and len(lengths) == 2 and all(map(is_int, lengths))
                and 2 <= lengths[0] <= lengths[1]):
            fail(self, 'row_length', 'a (min, max) tuple of ints with 2 <= min <= max')
        _check_range(self, 'box_edge_m', 0.01, 0.5)
        _check_range(self, 'row_box_edge_m', 0.01, 0.5)
        _check_range(self, 'row_height_m', 0.005, 0.5)
        _check_range(self, 'row_gap_m', 0.0, 0.05)
        _check_range(self, 'cylinder_radius_m', 0.005, 0.2)
        _check_range(self, 'cylinder_height_m', 0.01, 0.5)
        _check_range(self, 'clearance_m', 0.0, 0.2)
        _check_range(self, 'camera_distance_m', 0.2, 2.0)
        _check_range(self, 'camera_tilt_deg', 0.0, 60.0)
        _check_range(self, 'pair_gap_m', 0.0, 0.05)
        _check_range(self, 'can_cap_gap_m', 0.0, 0.05)
        _check_range(self, 'flat_box_edge_m', 0.01, 0.5)
        _check_range(self, 'flat_box_height_m', 0.005, 0.1)
        for name in ('flat_box_probability', 'row_probability', 'same_colour_row_probability',
                     'lying_cylinder_probability', 'stacked_box_probability',
                     'can_on_box_probability'):
            _check_probability(self, name)
        if not (is_number(self.camera_roll_deg_max) and 0 <= self.camera_roll_deg_max <= 45):
            fail(self, 'camera_roll_deg_max', 'a number in [0, 45]')


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


@dataclass
class _Draw:
    """The random choices of one round, drawn in a fixed order from one generator."""

    rng: np.random.Generator
    config: BenchSceneConfig
    yaw0: float = field(init=False)

    def __post_init__(self) -> None:
        self.yaw0 = float(self.rng.uniform(0.0, np.pi / 2))

    def yaw(self) -> float:
        """Mostly aligned with the round's dominant yaw (tidy tables), sometimes random."""
        if self.rng.uniform() < 0.6:
            quarter = int(self.rng.integers(4))
            return cast(float,
                        self.yaw0 + quarter * np.pi / 2 + np.deg2rad(self.rng.normal(0.0, 3.0)))
        return float(self.rng.uniform(0.0, 2 * np.pi))

    def look(self, height_m: float) -> tuple[tuple[float, float, float], Texture]:
        return random_colour(self.rng), random_texture(self.rng, 'box', height_m)

    def box(self, size_m: tuple[float, float, float]) -> SceneObject:
        colour, texture = self.look(size_m[2])
        return SceneObject(0, 'box', tuple(float(s) for s in size_m),
                           make_transform(rot_z(self.yaw()), np.zeros(3)), colour, texture)

    def free_box_size(self) -> tuple[float, float, float]:
        lo, hi = self.config.box_edge_m
        dx, dy, dz = (_log_uniform(self.rng, lo, hi) for _ in range(3))
        if self.rng.uniform() < self.config.flat_box_probability:
            dz = max(0.015, dz * float(self.rng.uniform(0.25, 0.5)))
        return dx, dy, dz

    def row(self, n: int) -> list[SceneObject]:
        """``n`` touching boxes of one height and depth along x, centred on the origin."""
        rng, config = self.rng, self.config
        height = float(rng.uniform(*config.row_height_m))
        depth = _log_uniform(rng, *config.row_box_edge_m)
        widths = [_log_uniform(rng, *config.row_box_edge_m) for _ in range(n)]
        gaps = [float(g) for g in rng.uniform(*config.row_gap_m, size=n - 1)]
        same = rng.uniform() < config.same_colour_row_probability
        shared = self.look(height)
        looks = [shared if same else self.look(height) for _ in range(n)]

        def make(size_m: tuple[float, float, float], T: np.ndarray) -> SceneObject:
            return SceneObject(0, 'box', tuple(float(v) for v in size_m), T, (0.0, 0.0, 0.0))

        boxes = grid_boxes(make, [widths], [depth], height, [gaps], [])
        return [replace(b, colour=look[0], texture=look[1], placement='row', group_id=1)
                for b, look in zip(boxes, looks, strict=True)]

    def pair(self) -> list[SceneObject]:
        """Two identical boxes (size, colour, texture) side by side along x, centred."""
        rng, config = self.rng, self.config
        height = float(rng.uniform(*config.row_height_m))
        width, depth = (_log_uniform(rng, *config.row_box_edge_m) for _ in range(2))
        gap = float(rng.uniform(*config.pair_gap_m))
        colour, texture = self.look(height)

        def make(size_m: tuple[float, float, float], T: np.ndarray) -> SceneObject:
            return SceneObject(0, 'box', tuple(float(v) for v in size_m), T, colour, texture,
                               placement='row', group_id=_PAIR_GROUP)

        return grid_boxes(make, [[width, width]], [depth], height, [[gap]], [])

    def flat_box(self) -> SceneObject:
        """Draw a thin box with a large footprint lying flat (a book, a tray)."""
        dx, dy = (_log_uniform(self.rng, *self.config.flat_box_edge_m) for _ in range(2))
        return self.box((dx, dy, float(self.rng.uniform(*self.config.flat_box_height_m))))

    def can_pair(self) -> list[SceneObject]:
        """Two upright cans of one height along x, caps ``can_cap_gap_m`` apart, centred."""
        first = self.can(False)
        second = self.can(False, height_m=first.size_m[1])
        gap = float(self.rng.uniform(*self.config.can_cap_gap_m))
        r1, r2 = first.size_m[0], second.size_m[0]
        xs = (-r2 - gap / 2, r1 + gap / 2)  # the pair's bounding box is centred on the origin
        return [replace(c, T_world_obj=make_transform(c.T_world_obj[:3, :3],
                                                      np.array([x, 0.0, 0.0])))
                for c, x in zip((first, second), xs, strict=True)]

    def can(self, lying: bool, scale: float = 1.0,
            height_m: float | None = None) -> SceneObject:
        """Draw a can posed at the origin; ``height_m`` None draws its height."""
        rng = self.rng
        radius = float(rng.uniform(*self.config.cylinder_radius_m)) * scale
        height = (float(rng.uniform(*self.config.cylinder_height_m)) if height_m is None
                  else float(height_m))
        yaw = float(rng.uniform(0.0, 2 * np.pi))
        colour, texture = random_colour(rng), random_texture(rng, 'cylinder', height)
        obj = SceneObject(0, 'cylinder', (radius, height),
                          make_transform(rot_z(yaw), np.zeros(3)), colour, texture)
        if lying:
            R = rot_z(yaw) @ rot_y(np.pi / 2)
            t = rot_z(yaw) @ np.array([-height / 2, 0.0, radius])
            obj = replace(obj, T_world_obj=make_transform(R, t), placement='lying')
        return obj


def _place_on_table(layout: Layout, draw: _Draw, make: Callable[..., SceneObject],
                    focus: np.ndarray,
                    attempts: int = 12) -> SceneObject | None:
    """Slide a freshly drawn object (``make()``) into the clutter; redraw when none fits."""
    for _ in range(attempts):
        obj = make()
        clearance = float(draw.rng.uniform(*draw.config.clearance_m))
        spot = find_compact(layout, obj, focus, clearance, 2.0 * float(_REGION_HALF_M.max()),
                            draw.rng)
        if spot is not None:
            return layout.add(spot)
    return None


def _stack_box(layout: Layout, draw: _Draw) -> SceneObject | None:
    """Place a box smaller than a box on the table, resting on its top face."""
    supports = [o for o in layout.objects if o.kind == 'box' and is_upright(o)
                and o.placement in ('table', 'row') and min(o.size_m[:2]) >= 0.06]
    if not supports:
        return None
    support = supports[int(draw.rng.integers(len(supports)))]
    dx, dy, _ = support.size_m
    lo, hi = draw.config.box_edge_m
    size = (max(lo, dx * float(draw.rng.uniform(0.5, 0.9))),
            max(lo, dy * float(draw.rng.uniform(0.5, 0.9))),
            _log_uniform(draw.rng, max(lo, 0.03), min(hi, 0.10)))
    yaw = np.arctan2(support.T_world_obj[1, 0], support.T_world_obj[0, 0])
    colour, texture = draw.look(size[2])
    obj = SceneObject(0, 'box', size, make_transform(
        rot_z(yaw + np.deg2rad(draw.rng.normal(0.0, 4.0))), np.zeros(3)), colour, texture)
    return place_stacked(layout, obj, support, draw.rng)


def _stack_can(layout: Layout, draw: _Draw) -> SceneObject | None:
    """Place an upright can on a box wide enough to hold it."""
    r_max = draw.config.cylinder_radius_m[1]
    supports = [o for o in layout.objects if o.kind == 'box' and is_upright(o)
                and o.placement in ('table', 'row') and min(o.size_m[:2]) >= 0.07]
    if not supports:
        return None
    support = supports[int(draw.rng.integers(len(supports)))]
    scale = min(1.0, 0.4 * min(support.size_m[:2]) / r_max)
    obj = replace(draw.can(lying=False, scale=scale), placement='stacked')
    return place_stacked(layout, obj, support, draw.rng)


def _place_group(layout: Layout, draw: _Draw, group: list[SceneObject],
                 focus: np.ndarray) -> bool:
    """Slide a rigid group (centred at the origin) into the clutter; False if it fits nowhere."""
    clearance = float(draw.rng.uniform(*draw.config.clearance_m))
    return bool(place_group(layout, group, draw.yaw(), focus, _REGION_HALF_M, clearance, True,
                            draw.rng))


def _standard_round(layout: Layout, draw: _Draw, focus: np.ndarray) -> None:
    """Today's mix: usually a row, free boxes and cans, sometimes a stack or a lying can."""
    rng, config = draw.rng, draw.config
    n_row = 0
    if config.n_boxes >= 2 and rng.uniform() < config.row_probability:
        n_row = int(rng.integers(config.row_length[0],
                                 min(config.row_length[1], config.n_boxes) + 1))
    stack_box = (config.n_boxes - n_row >= 1 and config.n_boxes >= 2
                 and rng.uniform() < config.stacked_box_probability)
    stack_can = (config.n_cylinders >= 1 and config.n_boxes >= 1
                 and rng.uniform() < config.can_on_box_probability)
    lying = config.n_cylinders - int(stack_can) >= 1 and (
        rng.uniform() < config.lying_cylinder_probability)

    if n_row:
        row = draw.row(n_row)
        placed = place_group(layout, row, draw.yaw(), focus, _REGION_HALF_M,
                             float(rng.uniform(*config.clearance_m)), True, rng)
        if not placed:
            n_row = 0  # no room for the row (never with the defaults): free boxes instead
    n_free = config.n_boxes - n_row - int(stack_box)
    for _ in range(n_free):
        _place_on_table(layout, draw, lambda: draw.box(draw.free_box_size()), focus)
    for k in range(config.n_cylinders - int(stack_can)):
        _place_on_table(layout, draw, lambda k=k: draw.can(lying and k == 0), focus)
    if stack_box and _stack_box(layout, draw) is None:
        _place_on_table(layout, draw, lambda: draw.box(draw.free_box_size()), focus)
    if stack_can and _stack_can(layout, draw) is None:
        _place_on_table(layout, draw, lambda: draw.can(False), focus)


def _hard_round(layout: Layout, draw: _Draw, focus: np.ndarray) -> None:
    """
    Build the hard mix: a row, an identical pair, a flat box and a can pair in every round.

    The boxes go, in this order of priority, to a row of ``row_length[0]`` boxes, the pair
    (2 boxes), the flat box (1), up to ``row_length[1]`` boxes in the row, then free boxes:
    with the default 5 boxes the row has 2 boxes (rows of 3 need 6 boxes or more), with 4 there
    is no flat box, with 3 no pair, with 1 only the flat box. Two cans or more give the can
    pair, further cans stand free (the first of them lies on its side with
    ``lying_cylinder_probability``); a single can stands free. Nothing is stacked. A group that
    finds no room (never with the defaults) is replaced by free objects.
    """
    rng, config = draw.rng, draw.config
    rest = config.n_boxes
    n_row = config.row_length[0] if rest >= config.row_length[0] else 0
    rest -= n_row
    n_pair = 2 if rest >= 2 else 0
    rest -= n_pair
    n_flat = 1 if rest >= 1 else 0
    rest -= n_flat
    if n_row and rest:
        extra = int(rng.integers(0, min(config.row_length[1] - n_row, rest) + 1))
        n_row, rest = n_row + extra, rest - extra

    n_free = rest
    if n_row and not _place_group(layout, draw, draw.row(n_row), focus):
        n_free += n_row
    if n_flat and _place_on_table(layout, draw, draw.flat_box, focus) is None:
        n_free += n_flat
    if n_pair and not _place_group(layout, draw, draw.pair(), focus):
        n_free += n_pair
    n_cans = config.n_cylinders
    if n_cans >= 2:
        n_cans -= 2 if _place_group(layout, draw, draw.can_pair(), focus) else 0
    for _ in range(n_free):
        _place_on_table(layout, draw, lambda: draw.box(draw.free_box_size()), focus)
    lying = rng.uniform() < config.lying_cylinder_probability
    for k in range(n_cans):
        _place_on_table(layout, draw, lambda k=k: draw.can(lying and k == 0), focus)


def round_scene(seed: int, round_index: int, config: BenchSceneConfig = BenchSceneConfig(),
                synthetic: SyntheticConfig | None = None) -> tuple[Scene, np.ndarray]:
    """
    Return the scene of round ``round_index`` of series ``seed`` and its observe pose.

    The pose ``T_world_cam`` (4, 4; optical frame) comes from :func:`observe_pose`. Both are
    pure functions of ``(seed, round_index, config, synthetic)``. The scene holds exactly
    ``config.n_boxes + config.n_cylinders`` objects unless the clutter region is full (then
    fewer; never in the default configuration). ``config.mix`` picks the standard rounds or
    the hard ones (see :func:`_hard_round`).
    """
    for name, value in (('seed', seed), ('round_index', round_index)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ValueError(f'{name} must be a non-negative integer, got {value!r}')
    synthetic = synthetic if synthetic is not None else SyntheticConfig()
    rng = np.random.default_rng([int(seed), int(round_index), *_MIX_STREAM[config.mix]])
    draw = _Draw(rng, config)
    table_half = np.array([rng.uniform(0.5, 0.8), rng.uniform(0.35, 0.5)])
    focus = rng.uniform(-1.0, 1.0, 2) * np.maximum(table_half - _REGION_HALF_M - 0.1, 0.0)
    layout = Layout(tuple(table_half))

    if config.mix == 'hard':
        _hard_round(layout, draw, focus)
    else:
        _standard_round(layout, draw, focus)
    everything = _assign_labels(_surroundings(rng, table_half, focus, False) + layout.objects)
    prefix = '' if config.mix == 'standard' else f'{config.mix}_'
    scene = Scene('mixed', everything[2:], everything[:2], table_half, focus,
                  name=f'grasp_{prefix}{int(seed):04d}_{int(round_index):03d}')
    return scene, observe_pose(rng, scene, config, synthetic)


def scene_from_objects(objects: list[SceneObject], table_half_m: tuple[float, float] = (0.6, 0.4),
                       name: str = 'grasp_scene', seed: int = 0) -> Scene:
    """
    Build a scene of hand-placed ``objects`` on a table centred at the origin (tests, examples).

    Object ids are given in list order (1..), so ``support_id`` must refer to earlier
    objects; segment labels are assigned as the generator does. ``seed`` draws the table's
    look only.
    """
    rng = np.random.default_rng(seed)
    table_half = np.asarray(table_half_m, float)
    numbered = [replace(o, object_id=i + 1) for i, o in enumerate(objects)]
    everything = _assign_labels(_surroundings(rng, table_half, np.zeros(2), False) + numbered)
    return Scene('mixed', everything[2:], everything[:2], table_half, np.zeros(2), name=name)


def _projected_inside(T_world_cam: np.ndarray, K: np.ndarray, corners_world: np.ndarray,
                      width: int, height: int) -> float:
    """Fraction of the points (N, 3) in front of the camera and inside the image margin."""
    T_cam_world = np.linalg.inv(T_world_cam)
    p = corners_world @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    z = p[:, 2]
    front = z > 0.05
    uv = (p[:, :2] / np.maximum(z, 1e-6)[:, None]) * np.diag(K)[:2] + K[:2, 2]
    m = _VIEW_MARGIN_PX
    inside = (front & (uv[:, 0] >= m) & (uv[:, 0] <= width - 1 - m) & (uv[:, 1] >= m)
              & (uv[:, 1] <= height - 1 - m))
    return float(inside.mean()) if len(inside) else 1.0


def observe_pose(rng: np.random.Generator, scene: Scene,
                 config: BenchSceneConfig = BenchSceneConfig(),
                 synthetic: SyntheticConfig | None = None, attempts: int = 40) -> np.ndarray:
    """
    Return the wrist camera's observe pose ``T_world_cam`` (4, 4; optical frame).

    The camera looks down at the centre of the clutter from ``config.camera_distance_m``,
    tilted ``config.camera_tilt_deg`` from vertical at a random azimuth, with a little roll.
    Poses whose eye comes near an object or that leave part of an object's bounding box out
    of the image are redrawn; after ``attempts`` the pose that sees the most is kept.
    """
    synthetic = synthetic if synthetic is not None else SyntheticConfig()
    K = intrinsics(synthetic)
    boxes = [o.oriented_box() for o in scene.objects]
    centres = np.array([b[0] for b in boxes]).reshape(-1, 3)
    axes = np.array([b[1] for b in boxes]).reshape(-1, 3, 3)
    halves = np.array([b[2] for b in boxes]).reshape(-1, 3)
    corners = (np.concatenate([obb_corners(*b) for b in boxes]) if boxes
               else np.zeros((0, 3)))
    centre_xy = centres[:, :2].mean(axis=0) if len(centres) else scene.focus_xy_m
    best, best_seen = None, -1.0
    T = np.eye(4)
    for _ in range(attempts):
        target = np.append(centre_xy + rng.normal(0.0, 0.02, 2), rng.uniform(0.0, 0.03))
        tilt = np.deg2rad(rng.uniform(*config.camera_tilt_deg))
        distance = rng.uniform(*config.camera_distance_m)
        azimuth = rng.uniform(0.0, 2 * np.pi)
        roll = np.deg2rad(rng.uniform(-config.camera_roll_deg_max, config.camera_roll_deg_max))
        T = orbit_pose(target, tilt, distance, azimuth, roll)
        eye = T[:3, 3]
        if obb_overlaps(eye, np.eye(3), np.full(3, _EYE_CLEARANCE_M), centres, axes,
                        halves).any():
            continue
        seen = _projected_inside(T, K, corners, synthetic.image_width_px,
                                 synthetic.image_height_px)
        if seen > best_seen:
            best, best_seen = T, seen
        if seen >= 1.0:
            break
    return best if best is not None else T
