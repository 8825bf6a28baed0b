"""
Ray-cast a scene with Open3D (headless, CPU) into a ground-truth-labelled RGB-D frame.

The scene's meshes are moved into the camera optical frame (x right, y down, z forward) and
one ray per pixel is cast from the origin through the pixel centre ``(u, v)``, in the
convention of ``geometry.cloud.backproject``. Ray directions have unit z, so the hit distance
is the depth, and normals and points come out in the camera frame without per-pixel
rotations. A second ray set tests occlusion towards the key light (cast shadows in colour);
the depth sensor's stereo shadow is found in image space (``sensor.stereo_visible``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any, cast

import numpy as np

from moransac_core.io.frames import Frame
from moransac_core.synthetic.config import SyntheticConfig
from moransac_core.synthetic.meshes import object_mesh
from moransac_core.synthetic.objects import SEGMENT_TEMPLATES
from moransac_core.synthetic.scene import Scene
from moransac_core.synthetic.sensor import apply_depth_sensor, incidence_cosine, pixel_rays
from moransac_core.synthetic.shading import Lighting, sample_lighting, shade

__all__ = ['RayHits', 'camera_rays', 'cast_camera_rays', 'render_frame', 'render_hits']

_SURFACE_OFFSET_M = 2e-4  # start of secondary rays above the surface, against self-hits


@dataclass
class _Geometry:
    """
    The whole scene as one Open3D triangle mesh in the camera frame, plus per-triangle tables.

    Each table has one extra last row, at index ``n_triangles``, that stands for a missed ray.
    """

    raycaster: Any
    n_triangles: int
    labels: np.ndarray  # (T + 1,) segment label
    objects: np.ndarray  # (T + 1,) object id
    geometry: np.ndarray  # (T + 1,) index into scene.all_objects(), -1 for a miss
    face_normals: np.ndarray  # (T + 1, 3) float32 camera frame, exact on planar triangles
    curved: np.ndarray  # (T + 1,) bool: interpolate the corner normals instead
    corner_normals: np.ndarray  # (T + 1, 3, 3) float32 camera-frame corner normals


@dataclass(frozen=True)
class RayHits:
    """
    Exact (noise-free) ray-cast results of an (H, W) image as flat (H * W, ...) arrays.

    ``hit`` marks pixels whose ray hit something; ``depth_m`` is 0, ``labels`` and ``objects``
    are 0 and ``geometry`` (index into ``scene.all_objects()``) is -1 elsewhere.
    ``normals_cam`` (unit, facing the camera; 0 where missed), ``points_cam`` and
    ``ray_dirs_cam`` (z-component 1) are (H * W, 3) float32 in the camera optical frame.
    """

    hit: np.ndarray
    depth_m: np.ndarray
    labels: np.ndarray
    objects: np.ndarray
    geometry: np.ndarray
    normals_cam: np.ndarray
    points_cam: np.ndarray
    ray_dirs_cam: np.ndarray


def _build(scene: Scene, T_cam_world: np.ndarray, n_segments: int) -> _Geometry:
    try:
        import open3d as o3d
    except ImportError as exc:
        raise ImportError('synthetic rendering needs open3d (pip install open3d)') from exc
    vertices, triangles, labels, objects, geometry, normals, curved = [], [], [], [], [], [], []
    n_vertices = 0
    for index, obj in enumerate(scene.all_objects()):
        mesh = object_mesh(obj, n_segments)
        T_cam_obj = T_cam_world @ obj.T_world_obj
        R, t = T_cam_obj[:3, :3], T_cam_obj[:3, 3]
        vertices.append(mesh.vertices @ R.T + t)
        triangles.append(mesh.triangles + n_vertices)
        n_vertices += len(mesh.vertices)
        labels.append(np.asarray(obj.segment_labels, np.int32)[mesh.segments])
        objects.append(np.full(len(mesh.triangles), obj.object_id, np.int32))
        geometry.append(np.full(len(mesh.triangles), index, np.int32))
        normals.append(mesh.corner_normals @ R.T)
        curved.append(np.array([c for _, c in SEGMENT_TEMPLATES[obj.kind]], bool)[mesh.segments])
    raycaster = o3d.t.geometry.RaycastingScene()
    raycaster.add_triangles(
        o3d.core.Tensor(np.concatenate(vertices).astype(np.float32)),  # type: ignore[call-overload]
        o3d.core.Tensor(np.concatenate(triangles).astype(np.uint32)),  # type: ignore[call-overload]
    )
    corner_normals = np.concatenate([*normals, np.zeros((1, 3, 3))]).astype(np.float32)
    return _Geometry(
        raycaster, len(corner_normals) - 1,
        np.concatenate([*labels, [0]]).astype(np.int32),
        np.concatenate([*objects, [0]]).astype(np.int32),
        np.concatenate([*geometry, [-1]]).astype(np.int32),
        np.ascontiguousarray(corner_normals[:, 0]), np.concatenate([*curved, [False]]),
        corner_normals,
    )


def _tensor(array: np.ndarray) -> object:
    """Wrap a float32 array as an Open3D tensor without copying (keep ``array`` alive)."""
    import open3d as o3d

    return o3d.core.Tensor.from_numpy(np.ascontiguousarray(array, dtype=np.float32))


def camera_rays(K: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Return the (H * W, 6) float32 rays ``[0, 0, 0, K^-1 [u, v, 1]]``, read-only (cached)."""
    return _camera_rays(tuple(np.asarray(K, np.float64).ravel()), tuple(shape))


@lru_cache(maxsize=4)
def _camera_rays(K_flat: tuple[float, ...], shape: tuple[int, int]) -> np.ndarray:
    dirs = pixel_rays(np.reshape(K_flat, (3, 3)), shape).reshape(-1, 3)
    rays = np.zeros((len(dirs), 6), np.float32)
    rays[:, 3:] = dirs
    rays.flags.writeable = False
    return rays


def cast_camera_rays(geometry: _Geometry, K: np.ndarray, shape: tuple[int, int]) -> RayHits:
    """Cast one ray per pixel of an ``shape`` (H, W) image and look up the ground truth."""
    rays = camera_rays(K, shape)
    dirs = rays[:, 3:]
    out = geometry.raycaster.cast_rays(_tensor(rays))
    t_hit = out['t_hit'].numpy()
    hit = np.isfinite(t_hit)
    tri = np.where(hit, out['primitive_ids'].numpy(), geometry.n_triangles).astype(np.int64)
    normals = np.take(geometry.face_normals, tri, axis=0)
    curved = np.flatnonzero(geometry.curved[tri])
    if len(curved):
        uv = np.take(out['primitive_uvs'].numpy(), curved, axis=0)
        corners = np.take(geometry.corner_normals, tri[curved], axis=0)
        smooth = ((1.0 - uv[:, :1] - uv[:, 1:]) * corners[:, 0] + uv[:, :1] * corners[:, 1]
                  + uv[:, 1:] * corners[:, 2])
        normals[curved] = smooth / np.linalg.norm(smooth, axis=1, keepdims=True)
    away = np.einsum('nc,nc->n', normals, dirs) > 0
    normals *= np.where(away, np.float32(-1), np.float32(1))[:, None]
    depth = np.where(hit, t_hit, np.float32(0))
    return RayHits(hit, depth, geometry.labels[tri], geometry.objects[tri],
                   geometry.geometry[tri], normals, depth[:, None] * dirs, dirs)


def _shadowed(geometry: _Geometry, hits: RayHits, towards_light: np.ndarray) -> np.ndarray:
    """Return True (H * W,) where a ray from the hit point towards the light meets a surface."""
    rays = np.empty((len(hits.hit), 6), np.float32)
    np.multiply(hits.normals_cam, np.float32(_SURFACE_OFFSET_M), out=rays[:, :3])
    rays[:, :3] += hits.points_cam
    rays[:, 3:] = towards_light
    return cast('np.ndarray',
                geometry.raycaster.test_occlusions(_tensor(rays)).numpy().astype(bool))


def render_hits(scene: Scene, T_world_cam: np.ndarray, K: np.ndarray, config: SyntheticConfig,
                ) -> tuple[RayHits, _Geometry]:
    """Build the scene in the camera frame and cast the primary rays."""
    geometry = _build(scene, np.linalg.inv(T_world_cam), config.curved_mesh_segments)
    shape = (config.image_height_px, config.image_width_px)
    return cast_camera_rays(geometry, K, shape), geometry


def _check_camera(T_world_cam: np.ndarray, K: np.ndarray) -> None:
    if K.shape != (3, 3) or not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f'K must be a finite (3, 3) pinhole matrix, got {K.tolist()}')
    R = T_world_cam[:3, :3] if T_world_cam.shape == (4, 4) else np.zeros((3, 3))
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ValueError('T_world_cam must be a (4, 4) rigid transform')


def render_frame(
    scene: Scene,
    T_world_cam: np.ndarray,
    K: np.ndarray,
    rng: np.random.Generator,
    config: SyntheticConfig | None = None,
) -> Frame:
    """
    Render ``scene`` seen by a camera at ``T_world_cam`` (4, 4; optical frame) with K (3, 3).

    Returns a Frame named ``scene.name`` with rgb, sensor-model depth (exact depth when
    ``config.sensor_noise`` is False), and the ground truth labels, objects and camera-frame
    normals described in the package docstring. ``rng`` drives lighting and noise only; the
    colour image does not depend on ``sensor_noise``.
    """
    config = config if config is not None else SyntheticConfig()
    K = np.asarray(K, np.float64)
    T_world_cam = np.asarray(T_world_cam, np.float64)
    _check_camera(T_world_cam, K)
    shape = (config.image_height_px, config.image_width_px)
    rng_light, rng_rgb, rng_depth = rng.spawn(3)
    hits, geometry = render_hits(scene, T_world_cam, K, config)
    lighting: Lighting = sample_lighting(rng_light)
    light_cam = (T_world_cam[:3, :3].T @ lighting.direction_world).astype(np.float32)
    lit = hits.hit
    if config.shadows:
        lit = hits.hit & ~_shadowed(geometry, hits, light_cam)
    normals_cam = hits.normals_cam.reshape(*shape, 3)
    cos_view = incidence_cosine(normals_cam, K)
    rgb = shade(scene, T_world_cam, hits, lit, cos_view.ravel(), light_cam, lighting, shape,
                rng_rgb, config)

    depth = hits.depth_m.reshape(shape)
    labels = hits.labels.reshape(shape).copy()
    if config.sensor_noise:
        depth, flying = apply_depth_sensor(depth, cos_view, K, rng_depth, config)
        labels[flying] = -1
    return Frame(
        rgb=rgb,
        depth_m=depth.astype(np.float32),
        K=K.copy(),
        labels=labels,
        objects=hits.objects.reshape(shape),
        normals=normals_cam,
        name=scene.name,
    )
