"""
The scene (objects on a table, floor, optional wall) and the seeded generator that lays it out.

World frame: z up, the table top is the plane z = 0 centred at the origin. A Scene holds no
camera; ``camera.sample_camera_pose`` picks one and ``render.render_frame`` draws it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, cast

import numpy as np

from moransac_core.synthetic.appearance import (
    plain_surface,
    random_colour,
    random_texture,
    table_appearance,
)
from moransac_core.synthetic.config import SCENE_KINDS, SyntheticConfig
from moransac_core.synthetic.kinds import KIND_SPECS, ROW_GAP_M, KindSpec
from moransac_core.synthetic.layout import (
    Layout,
    find_compact,
    find_random,
    grid_boxes,
    is_upright,
    place_group,
    place_leaning,
    place_stacked,
)
from moransac_core.synthetic.objects import (
    CURVED_LABEL_OFFSET,
    OBJECT_KINDS,
    SEGMENT_TEMPLATES,
    SceneObject,
    Segment,
    Texture,
)
from moransac_core.synthetic.poses import make_transform, rot_y, rot_z

__all__ = ['Scene', 'generate_scene', 'pick_kind']

_TABLE_THICKNESS_M = 0.03


@dataclass
class Scene:
    """
    A tabletop scene: movable ``objects`` and ``surroundings``, all with fixed segment labels.

    The ``objects`` have ids 1..; the ``surroundings`` (table, floor, wall) id 0.

    Attributes
    ----------
    kind : the scene kind it was generated as (``SCENE_KINDS``).
    objects : movable objects in placement order.
    surroundings : the table (a box whose top face is z = 0), the floor and maybe a wall.
    table_half_m : (2,) half size of the table top.
    focus_xy_m : (2,) centre of the clutter; cameras look near it.
    name : frame name used by ``render_frame``.
    has_wall : whether ``surroundings`` holds a wall (behind the table's +y edge).

    """

    kind: str
    objects: list[SceneObject]
    surroundings: list[SceneObject]
    table_half_m: np.ndarray
    focus_xy_m: np.ndarray
    name: str = 'synthetic'
    has_wall: bool = False

    def all_objects(self) -> list[SceneObject]:
        """Surroundings first, then objects: the geometry order of the renderer."""
        return [*self.surroundings, *self.objects]

    def segments(self) -> list[Segment]:
        """Every ground-truth segment of the scene, with its object id and curvedness."""
        out = []
        for obj in self.all_objects():
            for (name, curved), label in zip(
                    SEGMENT_TEMPLATES[obj.kind], obj.segment_labels, strict=True):
                out.append(Segment(label, obj.object_id, name, curved))
        return out

    def get(self, object_id: int) -> SceneObject:
        """Return the movable object with ``object_id``; KeyError if there is none."""
        for obj in self.objects:
            if obj.object_id == object_id:
                return obj
        raise KeyError(f'scene {self.name} has no object {object_id}')

    def dependants(self, object_id: int) -> list[SceneObject]:
        """Objects resting or leaning on ``object_id`` (directly)."""
        return [o for o in self.objects if o.support_id == object_id and o.placement in (
            'stacked', 'leaning')]

    def without(self, object_id: int) -> Scene:
        """
        Return a copy with one object removed; every other label and id stays the same.

        Objects that rested on it are left where they were (re-settling them is not done).
        """
        self.get(object_id)
        return replace(self, objects=[o for o in self.objects if o.object_id != object_id])


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


class _ObjectFactory:
    """Draws objects of one scene kind: sizes, orientations, colours, textures."""

    def __init__(self, rng: np.random.Generator, spec: KindSpec) -> None:
        self.rng = rng
        self.spec = spec
        self.dominant_yaw = rng.uniform(0.0, np.pi / 2)
        self._last_box: SceneObject | None = None

    def yaw(self) -> float:
        """Mostly aligned with the scene's dominant yaw (tidy packing), sometimes random."""
        if self.rng.uniform() < 0.6:
            quarter = int(self.rng.integers(4))
            yaw = self.dominant_yaw + quarter * np.pi / 2 + np.deg2rad(self.rng.normal(0, 2))
            return cast(float, yaw)
        return self.rng.uniform(0.0, 2 * np.pi)

    def box(self, size_m: tuple[float, float, float], T: np.ndarray,
            colour: tuple[float, float, float] | None = None,
            texture: Texture | None = None) -> SceneObject:
        """Make a box; without a colour it sometimes repeats the previous box's look."""
        if colour is None:
            if self._last_box is not None and self.rng.uniform() < 0.3:
                colour, texture = self._last_box.colour, self._last_box.texture
            else:
                colour = random_colour(self.rng)
                texture = random_texture(self.rng, 'box', size_m[2])
        obj = SceneObject(0, 'box', tuple(float(s) for s in size_m), T, colour,
                          texture or Texture())
        self._last_box = obj
        return obj

    def box_size(self, lo: float | None = None, hi: float | None = None,
                 ) -> tuple[float, float, float]:
        lo = lo if lo is not None else self.spec.box_edge_m[0]
        hi = hi if hi is not None else self.spec.box_edge_m[1]
        dx, dy, dz = (_log_uniform(self.rng, lo, hi) for _ in range(3))
        if self.rng.uniform() < 0.25:  # flat boxes: packs, books
            dz = max(0.012, dz * self.rng.uniform(0.25, 0.5))
        return dx, dy, dz

    def round_object(self, kind: str, scale: float = 1.0) -> SceneObject:
        """Make an upright or lying cylinder, a bowl or a mug at the origin."""
        rng, spec = self.rng, self.spec
        yaw = rng.uniform(0.0, 2 * np.pi)
        if kind == 'cylinder':
            radius = rng.uniform(*spec.cylinder_radius_m) * scale
            height = rng.uniform(*spec.cylinder_height_m)
            size: tuple[float, ...] = (radius, height)
        elif kind == 'bowl':
            radius = rng.uniform(*spec.bowl_radius_m) * scale
            height = radius * rng.uniform(0.4, 0.6)
            size = (radius, height, rng.uniform(0.003, 0.006))
        else:
            radius = rng.uniform(*spec.mug_radius_m) * scale
            height = radius * rng.uniform(2.0, 2.8)
            size = (radius, height, rng.uniform(0.003, 0.005))
        colour = random_colour(rng)
        texture = random_texture(rng, kind, height)
        obj = SceneObject(0, kind, size, make_transform(rot_z(yaw), np.zeros(3)), colour, texture)
        if kind == 'cylinder' and rng.uniform() < 0.2:
            R = rot_z(yaw) @ rot_y(np.pi / 2)
            t = rot_z(yaw) @ np.array([-height / 2, 0.0, radius])
            obj = replace(obj, T_world_obj=make_transform(R, t), placement='lying')
        return obj

    def free_object(self) -> SceneObject:
        """Any object of the kind's mix, at the origin, resting on the table."""
        kind = OBJECT_KINDS[self.rng.choice(4, p=np.array(self.spec.type_weights)
                                           / sum(self.spec.type_weights))]
        if kind == 'box':
            return self.box(self.box_size(), make_transform(rot_z(self.yaw()), np.zeros(3)))
        return self.round_object(kind)

    def stacked_object(self, support: SceneObject) -> SceneObject:
        """Something smaller than ``support`` to put on it (at the origin, base at z = 0)."""
        dx, dy, _ = support.size_m
        if self.rng.uniform() < 0.75 or min(dx, dy) < 0.05:
            size = (dx * self.rng.uniform(0.4, 1.0), dy * self.rng.uniform(0.4, 1.0),
                    self.box_size()[2])
            size = cast('tuple[float, float, float]', tuple(max(s, 0.015) for s in size))
            support_yaw = np.arctan2(support.T_world_obj[1, 0], support.T_world_obj[0, 0])
            yaw = (support_yaw + np.deg2rad(self.rng.normal(0, 4))
                   if self.rng.uniform() < 0.6 else self.rng.uniform(0, 2 * np.pi))
            return self.box(size, make_transform(rot_z(yaw), np.zeros(3)))
        kind = 'cylinder' if self.rng.uniform() < 0.6 else 'mug'
        radii = self.spec.cylinder_radius_m if kind == 'cylinder' else self.spec.mug_radius_m
        largest = radii[1]
        obj = self.round_object(kind, scale=min(1.0, 0.4 * min(dx, dy) / largest))
        upright = make_transform(rot_z(self.rng.uniform(0.0, 2 * np.pi)), np.zeros(3))
        return replace(obj, T_world_obj=upright, placement='stacked')

    def grid(self, group_id: int) -> list[SceneObject]:
        """Make a rows x columns grid of equal-height boxes with 1-4 mm gaps (coplanar tops)."""
        rng, spec = self.rng, self.spec
        n_rows = int(rng.integers(spec.row_rows[0], spec.row_rows[1] + 1))
        lo, hi = spec.row_box_edge_m
        height = rng.uniform(*spec.row_height_m)
        columns, gaps_x = [], []
        for _ in range(n_rows):
            n_cols = int(rng.integers(spec.row_columns[0], spec.row_columns[1] + 1))
            same_width = rng.uniform() < 0.5
            width = _log_uniform(rng, lo, hi)
            columns.append([width if same_width else _log_uniform(rng, lo, hi)
                            for _ in range(n_cols)])
            gaps_x.append(list(rng.uniform(*ROW_GAP_M, size=n_cols - 1)))
        depths = [_log_uniform(rng, lo, hi) for _ in range(n_rows)]
        gaps_y = list(rng.uniform(*ROW_GAP_M, size=n_rows - 1))
        scheme = rng.choice(['all', 'row', 'pairs'], p=[0.45, 0.3, 0.25])
        looks: list[tuple[Any, ...]] = []
        group_look = (random_colour(rng), random_texture(rng, 'box', height))
        for r, widths in enumerate(columns):
            row_look = (random_colour(rng), random_texture(rng, 'box', height))
            for c in range(len(widths)):
                if scheme == 'all':
                    looks.append(group_look)
                elif scheme == 'row':
                    looks.append(row_look)
                elif c % 2 == 1 and r % 2 == 0:
                    looks.append(looks[-1])
                else:
                    looks.append((random_colour(rng), random_texture(rng, 'box', height)))

        def make(size_m: tuple[float, float, float], T: np.ndarray) -> SceneObject:
            return SceneObject(0, 'box', tuple(float(v) for v in size_m), T, (0.0, 0.0, 0.0))

        boxes = grid_boxes(make, columns, depths, height, gaps_x, gaps_y)
        return [replace(b, colour=look[0], texture=look[1], placement='row', group_id=group_id)
                for b, look in zip(boxes, looks, strict=True)]


def _assign_labels(objects: list[SceneObject], first_planar: int = 1) -> list[SceneObject]:
    planar, curved = first_planar, CURVED_LABEL_OFFSET + 1
    out = []
    for obj in objects:
        labels = []
        for _, is_curved in SEGMENT_TEMPLATES[obj.kind]:
            if is_curved:
                labels.append(curved)
                curved += 1
            else:
                labels.append(planar)
                planar += 1
        out.append(replace(obj, segment_labels=tuple(labels)))
    return out


def _surroundings(rng: np.random.Generator, table_half: np.ndarray, focus: np.ndarray,
                  wall: bool) -> list[SceneObject]:
    table_height = rng.uniform(0.70, 0.78)
    colour, texture = table_appearance(rng)
    items = [SceneObject(0, 'box', (2 * table_half[0], 2 * table_half[1], _TABLE_THICKNESS_M),
                         make_transform(np.eye(3), np.array([0.0, 0.0, -_TABLE_THICKNESS_M])),
                         colour, texture, placement='fixture')]
    colour, texture = plain_surface(rng, 0.25, 0.5)
    items.append(SceneObject(0, 'plane', (8.0, 8.0),
                             make_transform(np.eye(3), np.array([0.0, 0.0, -table_height])),
                             colour, texture, placement='fixture'))
    if wall:
        R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # normal -y
        y = table_half[1] + rng.uniform(0.03, 0.4)
        colour, texture = plain_surface(rng, 0.6, 0.9)
        items.append(SceneObject(0, 'plane', (5.0, 2.6),
                                 make_transform(R, np.array([focus[0], y, 1.3 - table_height])),
                                 colour, texture, placement='fixture'))
    return items


def pick_kind(rng: np.random.Generator, config: SyntheticConfig, kind: str | None) -> str:
    """Pick the scene kind to build: ``kind``, else ``config.kind``, else (series) 50 % dense."""
    if kind is None:
        kind = config.kind
    if kind == 'series':
        if rng.uniform() < 0.5:
            return 'dense'
        return str(rng.choice(['mixed', 'sparse', 'rows'], p=[0.5, 0.2, 0.3]))
    if kind not in SCENE_KINDS:
        raise ValueError(f'unknown scene kind {kind!r}; choose from {SCENE_KINDS}')
    return kind


def generate_scene(
    rng: np.random.Generator,
    config: SyntheticConfig | None = None,
    kind: str | None = None,
) -> Scene:
    """
    Lay out a random tabletop scene of ``kind`` (default ``config.kind``), seeded by ``rng``.

    Order: grids of equal-height boxes, free objects (compact or random packing), boxes and
    cans stacked on boxes, boxes leaning on boxes; every step rejects overlapping placements.
    """
    config = config if config is not None else SyntheticConfig()
    kind = pick_kind(rng, config, kind)
    spec = KIND_SPECS[kind]
    table_half = np.array([rng.uniform(0.5, 0.8), rng.uniform(0.35, 0.5)])
    region = np.array(spec.region_half_m)
    focus = rng.uniform(-1.0, 1.0, 2) * np.maximum(table_half - region - 0.05, 0.0)
    factory = _ObjectFactory(rng, spec)
    layout = Layout(tuple(table_half))
    compact = spec.packing == 'compact'

    def clearance() -> float:
        return float(rng.uniform(*spec.clearance_m))

    n_groups = int(rng.integers(spec.row_groups[0], spec.row_groups[1] + 1))
    for group_id in range(1, n_groups + 1):
        place_group(layout, factory.grid(group_id), factory.yaw(), focus, region,
                    clearance(), compact, rng)
    for _ in range(int(rng.integers(spec.n_free_objects[0], spec.n_free_objects[1] + 1))):
        obj = factory.free_object()
        if compact:
            spot = find_compact(layout, obj, focus, clearance(), 1.5 * region.max(), rng)
        else:
            spot = find_random(layout, obj, focus, region, clearance(), rng)
        if spot is not None:
            layout.add(spot)
    for level in (1, 2):
        for support in list(layout.objects):
            stacked_on = support.placement == 'stacked'
            if support.kind != 'box' or not is_upright(support) or stacked_on != (level == 2):
                continue
            if rng.uniform() < spec.stack_probability / level:
                place_stacked(layout, factory.stacked_object(support), support, rng)
    for _ in range(int(rng.integers(spec.lean_attempts[0], spec.lean_attempts[1] + 1))):
        supports = [o for o in layout.objects
                    if o.kind == 'box' and o.placement in ('table', 'row') and is_upright(o)]
        if supports:
            support = supports[int(rng.integers(len(supports)))]
            place_leaning(layout, factory.box, support, rng)

    wall = bool(rng.uniform() < config.wall_probability)
    everything = _assign_labels(_surroundings(rng, table_half, focus, wall) + layout.objects)
    n_fixed = 3 if wall else 2
    return Scene(kind, everything[n_fixed:], everything[:n_fixed], table_half, focus,
                 name=f'synth_{kind}', has_wall=wall)
