"""
Removing an object from a scene: what rested on it drops onto whatever is below.

``Scene.without`` leaves dependants hanging in the air; :func:`remove_and_settle` lets them
fall straight down (no tipping, no sliding) until their base meets the highest top face under
their footprint, or the table. What stood on a dropped object moves down with it. A box that
leaned on the removed object falls flat on the table where it stood. Ids, labels, colours and
sizes never change, so the ground truth of every remaining surface keeps its label.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from moransac_core.synthetic.layout import is_upright
from moransac_core.synthetic.obb import obb_corners, obb_overlaps
from moransac_core.synthetic.objects import SceneObject
from moransac_core.synthetic.poses import make_transform
from moransac_core.synthetic.scene import Scene

__all__ = ['remove_and_settle', 'top_height_m']

_SHRINK_M = 1e-4  # footprints that only touch at their sides do not hold each other up


def top_height_m(obj: SceneObject) -> float:
    """Return the highest point of the object's bounding box, world z (metres)."""
    return float(obb_corners(*obj.oriented_box())[:, 2].max())


def _bottom_height_m(obj: SceneObject) -> float:
    return float(obb_corners(*obj.oriented_box())[:, 2].min())


def _shifted(obj: SceneObject, dz_m: float) -> SceneObject:
    T = obj.T_world_obj.copy()
    T[2, 3] += dz_m
    return replace(obj, T_world_obj=T)


def _landing(obj: SceneObject, others: list[SceneObject]) -> tuple[float, int]:
    """Height and id of what ``obj`` lands on when it drops straight down (0 = the table)."""
    bottom = _bottom_height_m(obj)
    if not others or bottom <= 1e-6:
        return 0.0, 0
    centre, axes, half = obj.oriented_box()
    if not is_upright(obj):  # sweep the world-aligned bounding box instead
        corners = obb_corners(centre, axes, half)
        centre, axes = corners.mean(axis=0), np.eye(3)
        half = np.abs(corners - centre).max(axis=0)
    # the footprint swept from the object's base down to the table
    swept_centre = np.array([centre[0], centre[1], bottom / 2])
    swept_half = np.maximum(np.array([half[0], half[1], bottom / 2]) - _SHRINK_M, 0.0)
    boxes = [o.oriented_box() for o in others]
    hits = obb_overlaps(swept_centre, axes, swept_half, np.array([b[0] for b in boxes]),
                        np.array([b[1] for b in boxes]), np.array([b[2] for b in boxes]))
    best_height, best_id = 0.0, 0
    for other, hit in zip(others, hits, strict=True):
        height = top_height_m(other)
        if hit and height <= bottom + 1e-6 and height > best_height:
            best_height, best_id = height, other.object_id
    return best_height, best_id


def _fall_flat(obj: SceneObject) -> SceneObject:
    """Lay a leaning box down on the table on its largest face, where its centre was."""
    size = np.asarray(obj.size_m, float)
    thin = int(np.argmin(size))
    keep = max((k for k in range(3) if k != thin), key=lambda k: size[k])
    direction = obj.T_world_obj[:3, keep].copy()
    direction[2] = 0.0
    norm = np.linalg.norm(direction)
    direction = direction / norm if norm > 1e-6 else np.array([1.0, 0.0, 0.0])
    R = np.zeros((3, 3))
    R[:, thin] = (0.0, 0.0, 1.0)
    R[:, keep] = direction
    third = 3 - thin - keep
    R[:, third] = np.cross(R[:, (third + 1) % 3], R[:, (third + 2) % 3])
    lo, hi = obj.local_bounds()
    centre = obj.oriented_box()[0]
    t = np.array([centre[0], centre[1], size[thin] / 2]) - R @ ((lo + hi) / 2)
    return replace(obj, T_world_obj=make_transform(R, t), placement='table', support_id=0)


def remove_and_settle(scene: Scene, object_id: int) -> Scene:
    """
    Return ``scene`` without object ``object_id``; what rested on it settles.

    Stacked dependants drop straight down onto the highest top under their footprint (or the
    table) and become ``'stacked'`` on it (or ``'table'``); what stood on them moves down by
    the same amount. Leaning dependants fall flat on the table. KeyError for an unknown id.
    """
    removed = scene.get(object_id)
    remaining = [o for o in scene.objects if o.object_id != removed.object_id]
    falling = [o.object_id for o in remaining if o.support_id == removed.object_id
               and o.placement in ('stacked', 'leaning')]
    by_id = {o.object_id: o for o in remaining}
    for dropped_id in sorted(falling, key=lambda i: _bottom_height_m(by_id[i])):
        obj = by_id[dropped_id]
        if obj.placement == 'leaning':
            by_id[dropped_id] = _fall_flat(obj)
            continue
        others = [o for i, o in by_id.items() if i != dropped_id
                  and not _rests_on(by_id, i, dropped_id)]
        height, support = _landing(obj, others)
        dz = height - _bottom_height_m(obj)
        placement = 'stacked' if support else ('table' if is_upright(obj) else 'lying')
        by_id[dropped_id] = replace(_shifted(obj, dz), support_id=support, placement=placement)
        for i in list(by_id):
            if i != dropped_id and _rests_on(by_id, i, dropped_id):
                by_id[i] = _shifted(by_id[i], dz)
    return replace(scene, objects=[by_id[o.object_id] for o in remaining])


def _rests_on(by_id: dict[int, SceneObject], object_id: int, base_id: int) -> bool:
    """Return True when ``object_id`` stands (directly or through others) on ``base_id``."""
    seen = set()
    current = by_id[object_id]
    while current.placement == 'stacked' and current.support_id in by_id:
        if current.support_id == base_id:
            return True
        if current.support_id in seen:
            return False
        seen.add(current.support_id)
        current = by_id[current.support_id]
    return False
