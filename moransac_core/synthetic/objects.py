"""
The scene description: objects with kind, size, pose, colour, texture and segment labels.

Object frames have their origin at the centre of the object's base and z along the object's
height: a box spans ``[-dx/2, dx/2] x [-dy/2, dy/2] x [0, dz]``. The description is independent
of any camera, so a scene can be re-rendered from another pose or with objects removed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    'CURVED_LABEL_OFFSET', 'OBJECT_KINDS', 'PLACEMENTS', 'SEGMENT_TEMPLATES', 'SceneObject',
    'Segment', 'Texture', 'is_curved_label', 'local_bounds', 'mug_handle',
]

CURVED_LABEL_OFFSET = 10000
"""Curved segments (cylinder sides, bowls, mugs) get labels above this; planar ones below."""

SEGMENT_TEMPLATES: dict[str, tuple[tuple[str, bool], ...]] = {
    'box': (('+x', False), ('-x', False), ('+y', False), ('-y', False),
            ('top', False), ('bottom', False)),
    'cylinder': (('top', False), ('bottom', False), ('side', True)),
    'bowl': (('foot', False), ('surface', True)),
    'mug': (('bottom', False), ('inner_bottom', False), ('surface', True)),
    'plane': (('plane', False),),
}
"""Per kind, the ``(name, curved)`` of each segment; the mesh tags triangles by this index."""

OBJECT_KINDS = ('box', 'cylinder', 'bowl', 'mug')
"""Kinds of movable objects; ``'plane'`` (floor, wall) and the table box are surroundings."""

PLACEMENTS = ('table', 'row', 'stacked', 'leaning', 'lying', 'fixture')
"""How an object rests: upright on the table, in a row, on another object, leaning, lying."""


@dataclass(frozen=True)
class Texture:
    """
    A procedural texture evaluated in the object frame, so it sticks to the surface.

    ``pattern`` is ``'plain'``, ``'stripes'``, ``'blotches'`` or ``'band'``; the pattern value
    ``s`` in [0, 1] mixes ``albedo = (1 - strength * s) * colour + strength * s * colour2``.
    ``direction`` (3,) is the stripe/band axis in the object frame; stripes have
    ``frequency_per_m``, a band is centred at ``offset_m`` along the axis with width
    ``1 / frequency_per_m``.
    """

    pattern: str = 'plain'
    colour2: tuple[float, float, float] = (1.0, 1.0, 1.0)
    strength: float = 0.0
    frequency_per_m: float = 20.0
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    offset_m: float = 0.0


@dataclass(frozen=True, eq=False)
class SceneObject:
    """
    One rigid object of the scene.

    Attributes
    ----------
    object_id : 1.. for movable objects, 0 for the table, floor and wall.
    kind : one of ``SEGMENT_TEMPLATES``.
    size_m : box ``(dx, dy, dz)``; cylinder ``(radius, height)``; bowl and mug
        ``(radius, height, wall)``; plane ``(dx, dy)`` (a rectangle in the object xy plane).
    T_world_obj : (4, 4) pose.
    colour : linear RGB albedo in [0, 1].
    texture : the surface pattern.
    segment_labels : the plane-instance label of each segment of ``SEGMENT_TEMPLATES[kind]``.
    placement : one of ``PLACEMENTS``.
    support_id : object id this one rests on (0 = table; for leaning: the box it leans on).
    group_id : row/grid the object belongs to (0 = none); boxes of one group share a height.

    """

    object_id: int
    kind: str
    size_m: tuple[float, ...]
    T_world_obj: np.ndarray
    colour: tuple[float, float, float]
    texture: Texture = field(default_factory=Texture)
    segment_labels: tuple[int, ...] = ()
    placement: str = 'table'
    support_id: int = 0
    group_id: int = 0

    def local_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the object-frame axis-aligned bounds ``(lo, hi)``, each (3,), metres."""
        return local_bounds(self.kind, self.size_m)

    def oriented_box(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the world bounding box as ``(centre (3,), axes (3, 3) columns, half (3,))``."""
        lo, hi = self.local_bounds()
        R = self.T_world_obj[:3, :3]
        centre = R @ ((lo + hi) / 2) + self.T_world_obj[:3, 3]
        return centre, R.copy(), (hi - lo) / 2


@dataclass(frozen=True)
class Segment:
    """One ground-truth segment: its label, owning object id, name and whether it is curved."""

    label: int
    object_id: int
    name: str
    curved: bool


def mug_handle(radius_m: float, height_m: float) -> tuple[float, float, float]:
    """Return the handle ``(ring_centre_x_m, ring_radius_m, tube_radius_m)`` of a mug."""
    ring_radius = 0.3 * height_m
    tube_radius = min(0.006, 0.12 * height_m)
    return radius_m - 0.3 * ring_radius, ring_radius, tube_radius


def local_bounds(kind: str, size_m: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Object-frame bounds ``(lo, hi)`` of a ``kind`` object of ``size_m`` (see SceneObject)."""
    if kind == 'box':
        dx, dy, dz = size_m
        return np.array([-dx / 2, -dy / 2, 0.0]), np.array([dx / 2, dy / 2, dz])
    if kind in ('cylinder', 'bowl'):
        r, h = size_m[0], size_m[1]
        return np.array([-r, -r, 0.0]), np.array([r, r, h])
    if kind == 'mug':
        r, h = size_m[0], size_m[1]
        x_ring, ring, tube = mug_handle(r, h)
        return np.array([-r, -r, 0.0]), np.array([x_ring + ring + tube, r, h])
    if kind == 'plane':
        dx, dy = size_m
        return np.array([-dx / 2, -dy / 2, 0.0]), np.array([dx / 2, dy / 2, 0.0])
    raise ValueError(f'unknown object kind {kind!r}')


def is_curved_label(labels: np.ndarray | int) -> np.ndarray | bool:
    """Return True where a label is of a curved segment (labels above ``CURVED_LABEL_OFFSET``)."""
    return np.asarray(labels) > CURVED_LABEL_OFFSET
