"""
Physically plausible placement on the table top (world z = 0, table centred at the origin).

Every placement is checked with oriented-box overlap against all placed objects and must stay
on the table. Objects rest upright or lying on the table, on the top face of a box (stacked),
or lean with one bottom edge on the table and one face on the top edge of a box.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from moransac_core.synthetic.obb import BOX_CORNER_SIGNS, obb_corners, obb_overlaps
from moransac_core.synthetic.objects import SceneObject
from moransac_core.synthetic.poses import make_transform, rot_y, rot_z

__all__ = [
    'CONTACT_CLEARANCE_M', 'LEAN_GAP_M', 'Layout', 'MakeBox', 'find_compact', 'find_random',
    'grid_boxes', 'is_upright', 'leaning_pose', 'moved', 'place_group', 'place_leaning',
    'place_stacked', 'top_height_m',
]

CONTACT_CLEARANCE_M = -2e-4
"""Clearance for placements that touch by design (stacked, leaning): contact is allowed."""

LEAN_GAP_M = 1e-3
"""Horizontal gap between a leaning box's face and the edge it leans on, against overlap."""

_EDGE_MARGIN_M = 0.01  # objects keep this far from the table edge


def is_upright(obj: SceneObject) -> bool:
    """Return True when the object's z axis is world up (its top face is horizontal)."""
    return bool(obj.T_world_obj[2, 2] > 1 - 1e-9)


def top_height_m(obj: SceneObject) -> float:
    """World height of an upright box's top face."""
    return float(obj.T_world_obj[2, 3] + obj.size_m[2])


class Layout:
    """
    The objects placed so far, with their bounding boxes for overlap tests.

    ``table_half_m`` (2,) is the half size of the table top; ids are given in placement order.
    """

    def __init__(self, table_half_m: tuple[float, float]) -> None:
        self.table_half_m = np.asarray(table_half_m, float)
        self.objects: list[SceneObject] = []
        self._centres = np.zeros((0, 3))
        self._axes = np.zeros((0, 3, 3))
        self._halves = np.zeros((0, 3))

    def is_free(self, centre: np.ndarray, axes: np.ndarray, half: np.ndarray,
                clearance_m: float) -> bool:
        """Return True when the box is on the table and keeps ``clearance_m`` from every object."""
        return bool(self.free_at(np.asarray(centre)[None], axes, half, clearance_m)[0])

    def free_at(self, centres: np.ndarray, axes: np.ndarray, half: np.ndarray,
                clearance_m: float) -> np.ndarray:
        """``is_free`` for one box shape at K positions ``centres`` (K, 3); returns (K,)."""
        corners = (BOX_CORNER_SIGNS * half) @ axes.T  # (8, 3) about the centre
        low = centres[:, 2] + corners[:, 2].min() >= -1e-6
        extent = np.abs(corners[:, :2]).max(axis=0)
        inside = np.all(np.abs(centres[:, :2]) + extent <= self.table_half_m - _EDGE_MARGIN_M,
                        axis=1)
        ok: np.ndarray = low & inside
        if ok.any() and len(self._centres):
            hits = obb_overlaps(centres[ok], axes, half + clearance_m,
                                self._centres, self._axes, self._halves)
            ok[ok] = ~hits.any(axis=1)
        return ok

    def fits(self, obj: SceneObject, clearance_m: float) -> bool:
        """``is_free`` for an object at its current pose."""
        return self.is_free(*obj.oriented_box(), clearance_m)

    def add(self, obj: SceneObject) -> SceneObject:
        """Place ``obj`` without checks, give it the next object id and return it."""
        obj = replace(obj, object_id=len(self.objects) + 1)
        centre, axes, half = obj.oriented_box()
        self._centres = np.vstack([self._centres, centre])
        self._axes = np.concatenate([self._axes, axes[None]])
        self._halves = np.vstack([self._halves, half])
        self.objects.append(obj)
        return obj


def moved(obj: SceneObject, shift_m: np.ndarray) -> SceneObject:
    """Return ``obj`` translated by ``shift_m`` (3,)."""
    T = obj.T_world_obj.copy()
    T[:3, 3] += shift_m
    return replace(obj, T_world_obj=T)


MakeBox = Callable[[tuple[float, float, float], np.ndarray], SceneObject]
"""Builds a box object from ``size_m`` and ``T_world_obj``."""


def find_compact(layout: Layout, obj: SceneObject, focus_xy: np.ndarray, clearance_m: float,
                 reach_m: float, rng: np.random.Generator, attempts: int = 6,
                 ) -> SceneObject | None:
    """
    Slide ``obj`` (posed at the origin) in from a random direction towards ``focus_xy``.

    Returns it moved to the first free spot within ``reach_m`` of the focus (1 cm steps,
    refined to 1 mm), so it nearly touches (``clearance_m``) what is already there; None if no
    direction has room. Does not add it to the layout.
    """
    centre, axes, half = obj.oriented_box()
    step = 0.01
    radii = np.arange(0.0, reach_m, step)

    def free(r: np.ndarray, direction: np.ndarray) -> np.ndarray:
        shift = focus_xy + np.asarray(r)[..., None] * direction
        spots = centre + np.concatenate([shift, np.zeros((len(shift), 1))], axis=1)
        return layout.free_at(spots, axes, half, clearance_m)

    for _ in range(attempts):
        angle = rng.uniform(0.0, 2 * np.pi)
        direction = np.array([np.cos(angle), np.sin(angle)])
        ok = np.flatnonzero(free(radii, direction))
        if len(ok) == 0:
            continue
        found = radii[ok[0]]
        if found > 0:  # refine to 1 mm between the last blocked and the first free radius
            fine = np.linspace(found - step, found, 11)[1:]
            found = fine[np.flatnonzero(free(fine, direction))[0]]
        return moved(obj, np.append(focus_xy + found * direction, 0.0))
    return None


def find_random(layout: Layout, obj: SceneObject, focus_xy: np.ndarray,
                 region_half_m: np.ndarray, clearance_m: float, rng: np.random.Generator,
                 attempts: int = 40) -> SceneObject | None:
    """Return ``obj`` (posed at the origin) moved to a free uniform spot of the region."""
    for _ in range(attempts):
        xy = focus_xy + rng.uniform(-1.0, 1.0, 2) * region_half_m
        candidate = moved(obj, np.append(xy, 0.0))
        if layout.fits(candidate, clearance_m):
            return candidate
    return None


def place_stacked(layout: Layout, obj: SceneObject, support: SceneObject,
                  rng: np.random.Generator, attempts: int = 10) -> SceneObject | None:
    """
    Rest ``obj`` (posed at the origin, base at z = 0) on the top face of the box ``support``.

    The object's centre stays over the inner 70 % of the support's top, so it is stable.
    """
    if support.kind != 'box' or not is_upright(support):
        return None
    dx, dy, _ = support.size_m
    for _ in range(attempts):
        local = np.array([rng.uniform(-0.35, 0.35) * dx, rng.uniform(-0.35, 0.35) * dy,
                          support.size_m[2]])
        spot = support.T_world_obj[:3, :3] @ local + support.T_world_obj[:3, 3]
        candidate = replace(moved(obj, spot), placement='stacked',
                            support_id=support.object_id)
        if layout.fits(candidate, CONTACT_CLEARANCE_M):
            return layout.add(candidate)
    return None


def leaning_pose(support: SceneObject, face: int, size_m: tuple[float, float, float],
                 tilt_rad: float, lateral_m: float) -> np.ndarray:
    """
    Pose of a box ``size_m = (thickness, width, length)`` leaning on an upright box.

    Its inner bottom edge rests on the table in front of side ``face`` (0..3: +x, -x, +y, -y
    of the support), its inner face touches the support's top edge, and it is tilted
    ``tilt_rad`` from vertical towards the support. ``lateral_m`` shifts it along the face.
    """
    R_s = support.T_world_obj[:3, :3]
    axis, sign = divmod(face, 2)[0], (1.0 if face % 2 == 0 else -1.0)
    normal = sign * R_s[:, axis]
    along = np.cross(np.array([0.0, 0.0, 1.0]), normal)
    half_depth = support.size_m[axis] / 2
    height = top_height_m(support)
    face_origin = support.T_world_obj[:3, 3] + half_depth * normal
    face_origin[2] = 0.0
    R_face = np.stack([normal, along, np.array([0.0, 0.0, 1.0])], axis=1)
    thickness = size_m[0]
    foot = height * np.tan(tilt_rad) + LEAN_GAP_M / np.cos(tilt_rad)
    base_centre = np.array([foot, lateral_m, 0.0]) + thickness / 2 * np.array(
        [np.cos(tilt_rad), 0.0, np.sin(tilt_rad)])
    return make_transform(R_face @ rot_y(-tilt_rad), face_origin + R_face @ base_centre)


def place_leaning(layout: Layout, make_box: MakeBox, support: SceneObject,
                  rng: np.random.Generator, attempts: int = 6) -> SceneObject | None:
    """
    Lean a new box on ``support`` (an upright box on the table), or prop it up as a ramp.

    ``make_box(size_m, T_world_obj)`` builds the box. The length is drawn so the centre of
    mass lies between the table contact and the support edge (a stable lean).
    """
    if support.kind != 'box' or not is_upright(support) or support.placement not in (
            'table', 'row'):
        return None
    height = top_height_m(support)
    if height < 0.02:
        return None
    for _ in range(attempts):
        face = int(rng.integers(4))
        axis = 1 - face // 2
        half_width = support.size_m[axis] / 2
        ramp = height < 0.06 and rng.uniform() < 0.5
        tilt = np.deg2rad(rng.uniform(55.0, 72.0) if ramp else rng.uniform(12.0, 35.0))
        reach = height / np.cos(tilt)
        lo, hi = 1.1 * reach + 0.005, min(1.9 * reach, 0.35)
        if lo >= hi:
            continue
        size = (rng.uniform(0.006, 0.03) if ramp else rng.uniform(0.01, 0.05),
                rng.uniform(0.6, 1.6) * half_width * 2, rng.uniform(lo, hi))
        lateral = rng.uniform(-0.5, 0.5) * half_width
        candidate = make_box(size, leaning_pose(support, face, size, tilt, lateral))
        candidate = replace(candidate, placement='leaning', support_id=support.object_id)
        if layout.fits(candidate, CONTACT_CLEARANCE_M):
            return layout.add(candidate)
    return None


def grid_boxes(make_box: MakeBox, columns: list[list[float]], depths: list[float],
               height_m: float, gaps_x: list[list[float]], gaps_y: list[float],
               ) -> list[SceneObject]:
    """
    Boxes of one height in rows along x with the given gaps, centred on the origin.

    ``columns[r]`` are the widths of row r, ``depths[r]`` its depth, ``gaps_x[r]`` the gaps
    between its boxes and ``gaps_y`` the gaps between rows. ``make_box(size_m, T)`` builds one.
    """
    boxes = []
    y = 0.0
    for r, widths in enumerate(columns):
        x = 0.0
        for c, width in enumerate(widths):
            centre = np.array([x + width / 2, y + depths[r] / 2, 0.0])
            boxes.append(make_box((width, depths[r], height_m), make_transform(np.eye(3), centre)))
            x += width + (gaps_x[r][c] if c < len(gaps_x[r]) else 0.0)
        y += depths[r] + (gaps_y[r] if r < len(gaps_y) else 0.0)
    lo = np.min([b.oriented_box()[0] - b.oriented_box()[2] for b in boxes], axis=0)
    hi = np.max([b.oriented_box()[0] + b.oriented_box()[2] for b in boxes], axis=0)
    shift = -(lo + hi) / 2
    shift[2] = 0.0
    return [moved(b, shift) for b in boxes]


def place_group(layout: Layout, boxes: list[SceneObject], yaw_rad: float, focus_xy: np.ndarray,
                region_half_m: np.ndarray, clearance_m: float, compact: bool,
                rng: np.random.Generator) -> list[SceneObject]:
    """Place a rigid group of boxes (centred at the origin) as one unit; [] if it fits nowhere."""
    R = rot_z(yaw_rad)
    posed = [replace(b, T_world_obj=make_transform(R, R @ b.T_world_obj[:3, 3])) for b in boxes]
    corners = np.concatenate([obb_corners(*b.oriented_box()) for b in boxes])
    size = corners.max(axis=0) - corners.min(axis=0)  # the group is centred on the origin
    hull = replace(boxes[0], kind='box', size_m=tuple(size),
                   T_world_obj=make_transform(R, np.zeros(3)))
    if compact:
        placed = find_compact(layout, hull, focus_xy, clearance_m, 2 * region_half_m.max(), rng)
    else:
        placed = find_random(layout, hull, focus_xy, region_half_m, clearance_m, rng)
    if placed is None:
        return []
    shift = placed.T_world_obj[:3, 3] - hull.T_world_obj[:3, 3]
    return [layout.add(moved(b, shift)) for b in posed]
