"""
The colour image: procedural albedo in the object frame, Lambertian shading, sensor noise.

Radiance is ``albedo * (ambient + key * max(n.l, 0) * lit + head * max(-n.v, 0))`` with a
directional key light from above (cast shadows when ``lit`` comes from occlusion rays) and a
weak light at the camera; then exposure, Gaussian noise and 8-bit quantization.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np

from moransac_core.synthetic.config import SyntheticConfig
from moransac_core.synthetic.objects import Texture

if TYPE_CHECKING:
    from moransac_core.synthetic.render import RayHits
    from moransac_core.synthetic.scene import Scene

__all__ = ['Lighting', 'albedo', 'sample_lighting', 'shade']

_BACKGROUND = np.array([0.08, 0.08, 0.09])
_AUXILIARY = np.array([0.31, 0.52, 0.79])  # any fixed direction not along a texture axis


@dataclass(frozen=True)
class Lighting:
    """A key light (unit world direction towards the light) plus ambient and camera light."""

    direction_world: np.ndarray
    key: float
    ambient: float
    head: float
    exposure: float


def sample_lighting(rng: np.random.Generator) -> Lighting:
    """Return a random key light 35-85 degrees above the table, with random intensities."""
    azimuth = rng.uniform(0.0, 2 * np.pi)
    elevation = np.deg2rad(rng.uniform(35.0, 85.0))
    direction = np.array([np.cos(elevation) * np.cos(azimuth),
                          np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    return Lighting(direction, rng.uniform(0.45, 0.75), rng.uniform(0.2, 0.35),
                    rng.uniform(0.1, 0.25), rng.uniform(0.85, 1.15))


def _pattern(texture: Texture, p: np.ndarray) -> np.ndarray:
    """Pattern value (N,) in [0, 1] at object-frame points (N, 3)."""
    if texture.pattern == 'plain' or texture.strength == 0:
        return np.zeros(len(p), np.float32)
    direction = np.asarray(texture.direction, np.float32)
    omega = np.float32(2 * np.pi * texture.frequency_per_m)
    along = np.einsum('nc,c->n', p, direction)
    if texture.pattern == 'stripes':
        return cast('np.ndarray', np.clip(3 * np.sin(omega * along), -1, 1) * 0.5 + 0.5)
    if texture.pattern == 'band':
        return cast('np.ndarray', (np.abs(along - texture.offset_m)
                                   < 0.5 / texture.frequency_per_m).astype(np.float32))
    second = np.cross(direction, _AUXILIARY)
    second = (second / np.linalg.norm(second)).astype(np.float32)
    third = np.cross(direction, second).astype(np.float32)
    across = np.einsum('nc,c->n', p, second)
    third_axis = np.einsum('nc,c->n', p, third)
    wave = (np.sin(omega * along + 1.3) * np.sin(0.83 * omega * across)
            + 0.6 * np.sin(1.9 * omega * third_axis + 0.4))
    return cast('np.ndarray', np.clip(0.5 + 0.35 * wave, 0, 1))


def albedo(scene: Scene, T_world_cam: np.ndarray, geometry: np.ndarray, points_cam: np.ndarray,
           ) -> np.ndarray:
    """
    Albedo (N, 3) float32 in [0, 1] of N camera-frame points (N, 3) on objects ``geometry``.

    ``geometry`` (N,) indexes ``scene.all_objects()``; -1 gets the background colour. Patterns
    are evaluated at the object-frame position, so they move with the object. The points are
    sorted by object once and processed in contiguous runs.
    """
    objects = scene.all_objects()
    T_cam_world = np.linalg.inv(T_world_cam)
    order = np.argsort(geometry.astype(np.int16), kind='stable')  # radix sort
    bounds = np.searchsorted(geometry[order], np.arange(-1, len(objects) + 1))
    points = np.take(points_cam, order, axis=0)
    out = np.empty((len(geometry), 3), np.float32)
    out[bounds[0]:bounds[1]] = _BACKGROUND
    for g, obj in enumerate(objects):
        run = slice(bounds[g + 1], bounds[g + 2])
        if run.start == run.stop:
            continue
        T_cam_obj = (T_cam_world @ obj.T_world_obj).astype(np.float32)
        p = np.einsum('nc,cd->nd', points[run] - T_cam_obj[:3, 3], T_cam_obj[:3, :3])
        s = (_pattern(obj.texture, p) * obj.texture.strength)[:, None]
        out[run] = ((1 - s) * np.asarray(obj.colour, np.float32)
                    + s * np.asarray(obj.texture.colour2, np.float32))
    inverse = np.empty_like(order)
    inverse[order] = np.arange(len(order))
    return np.take(out, inverse, axis=0)


def shade(
    scene: Scene,
    T_world_cam: np.ndarray,
    hits: RayHits,
    lit: np.ndarray,
    cos_view: np.ndarray,
    light_cam: np.ndarray,
    lighting: Lighting,
    shape: tuple[int, int],
    rng: np.random.Generator,
    config: SyntheticConfig,
) -> np.ndarray:
    """
    Return the (H, W, 3) uint8 colour image of the ray hits.

    ``lit`` (H * W,) is True where the key light arrives; ``cos_view`` (H * W,) is the cosine
    between the normal and the ray back to the camera (the camera light's incidence);
    ``light_cam`` (3,) is the key light direction in the camera frame.
    """
    base = albedo(scene, T_world_cam, hits.geometry, hits.points_cam)
    base *= 1 + np.float32(config.albedo_noise_std) * rng.standard_normal(
        (len(base), 1), dtype=np.float32)
    key = np.maximum(np.einsum('nc,c->n', hits.normals_cam, light_cam), 0.0)
    shading = lighting.ambient + lighting.key * key * lit + lighting.head * cos_view
    image = base * np.where(hits.hit, lighting.exposure * shading, 1.0)[:, None]
    image += np.float32(config.rgb_noise_std) * rng.standard_normal(image.shape, dtype=np.float32)
    return cast('np.ndarray',
                (np.clip(image, 0.0, 1.0) * 255 + 0.5).astype(np.uint8).reshape(*shape, 3))
