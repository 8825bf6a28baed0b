"""
Triangle meshes of scene objects in their object frame, tagged by segment.

Every mesh carries, per triangle, the index of its segment in ``SEGMENT_TEMPLATES[kind]`` and
the normals at its three corners: the face normal on planar segments, the analytic surface
normal on curved ones, so interpolated normals are smooth. Normal signs are arbitrary; the
renderer turns them towards the camera.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from moransac_core.synthetic.objects import SceneObject, mug_handle

__all__ = [
    'Mesh', 'bowl_mesh', 'box_mesh', 'cylinder_mesh', 'mug_mesh', 'object_mesh', 'plane_mesh',
    'revolve',
]


@dataclass(frozen=True)
class Mesh:
    """
    A tagged triangle mesh.

    Attributes
    ----------
    vertices : (V, 3) float64 object frame, metres.
    triangles : (T, 3) int64 vertex indices.
    segments : (T,) int64 segment index into ``SEGMENT_TEMPLATES[kind]``.
    corner_normals : (T, 3, 3) float64 unit normal at each triangle corner.

    """

    vertices: np.ndarray
    triangles: np.ndarray
    segments: np.ndarray
    corner_normals: np.ndarray


def _concat(parts: list[Mesh]) -> Mesh:
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts[:-1]])
    return Mesh(
        np.concatenate([p.vertices for p in parts]),
        np.concatenate([p.triangles + o for p, o in zip(parts, offsets, strict=True)]),
        np.concatenate([p.segments for p in parts]),
        np.concatenate([p.corner_normals for p in parts]),
    )


def _part(vertices: np.ndarray, normals: np.ndarray, triangles: np.ndarray, segment: int) -> Mesh:
    segments = np.full(len(triangles), segment, np.int64)
    return Mesh(vertices, triangles, segments, normals[triangles])


def _grid_triangles(rows: int, cols: int, wrap: bool) -> np.ndarray:
    """Triangles of a rows x cols vertex grid (row-major), optionally closed along columns."""
    r: np.ndarray
    c: np.ndarray
    r, c = np.meshgrid(np.arange(rows - 1), np.arange(cols if wrap else cols - 1), indexing='ij')
    r, c = r.ravel(), c.ravel()
    c1 = (c + 1) % cols
    a, b, d, e = r * cols + c, (r + 1) * cols + c, (r + 1) * cols + c1, r * cols + c1
    return np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, e], 1)])


def revolve(profile_rz: np.ndarray, normal_rz: np.ndarray, n_segments: int, segment: int) -> Mesh:
    """
    Sweep a profile about the object z axis.

    ``profile_rz`` (P, 2) are ``(radius, z)`` points, ``normal_rz`` (P, 2) the surface normal
    in the ``(r, z)`` half-plane at each point.
    """
    angle = np.linspace(0.0, 2 * np.pi, n_segments, endpoint=False)
    cos, sin = np.cos(angle)[None, :], np.sin(angle)[None, :]
    r, z = profile_rz[:, :1], profile_rz[:, 1:]
    nr, nz = normal_rz[:, :1], normal_rz[:, 1:]
    vertices = np.stack([r * cos, r * sin, np.broadcast_to(z, (len(r), n_segments))], -1)
    normals = np.stack([nr * cos, nr * sin, np.broadcast_to(nz, (len(r), n_segments))], -1)
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    triangles = _grid_triangles(len(profile_rz), n_segments, wrap=True)
    return _part(vertices.reshape(-1, 3), normals.reshape(-1, 3), triangles, segment)


def _disc(radius: float, z: float, up: bool, n_segments: int, segment: int) -> Mesh:
    normal = [[0.0, 1.0 if up else -1.0]] * 2
    return revolve(np.array([[0.0, z], [radius, z]]), np.array(normal), n_segments, segment)


def _unit_box() -> Mesh:
    """Build the box ``[-1/2, 1/2]^2 x [0, 1]``; segments ``+x, -x, +y, -y, top, bottom``."""
    faces = [  # (normal, four corners counter-clockwise seen from outside)
        ((1, 0, 0), [(1, -1, 0), (1, 1, 0), (1, 1, 2), (1, -1, 2)]),
        ((-1, 0, 0), [(-1, 1, 0), (-1, -1, 0), (-1, -1, 2), (-1, 1, 2)]),
        ((0, 1, 0), [(1, 1, 0), (-1, 1, 0), (-1, 1, 2), (1, 1, 2)]),
        ((0, -1, 0), [(-1, -1, 0), (1, -1, 0), (1, -1, 2), (-1, -1, 2)]),
        ((0, 0, 1), [(-1, -1, 2), (1, -1, 2), (1, 1, 2), (-1, 1, 2)]),
        ((0, 0, -1), [(-1, 1, 0), (1, 1, 0), (1, -1, 0), (-1, -1, 0)]),
    ]
    quad = np.array([[0, 1, 2], [0, 2, 3]])
    parts = [
        _part(np.array(corners, float) / 2, np.tile(np.array(normal, float), (4, 1)), quad, k)
        for k, (normal, corners) in enumerate(faces)
    ]
    return _concat(parts)


_UNIT_BOX = _unit_box()


def box_mesh(dx: float, dy: float, dz: float) -> Mesh:
    """Six quads of a box on its base; segments ``+x, -x, +y, -y, top, bottom``."""
    return replace(_UNIT_BOX, vertices=_UNIT_BOX.vertices * np.array([dx, dy, dz]))


def plane_mesh(dx: float, dy: float) -> Mesh:
    """Build a rectangle in the object xy plane, normal +z; one segment."""
    corners = np.array([[-dx / 2, -dy / 2, 0], [dx / 2, -dy / 2, 0],
                        [dx / 2, dy / 2, 0], [-dx / 2, dy / 2, 0]], float)
    return _part(corners, np.tile([0.0, 0.0, 1.0], (4, 1)), np.array([[0, 1, 2], [0, 2, 3]]), 0)


def cylinder_mesh(radius: float, height: float, n_segments: int) -> Mesh:
    """Build a closed can: segments ``top, bottom`` (planar caps) and ``side`` (curved)."""
    side = revolve(np.array([[radius, 0.0], [radius, height]]), np.array([[1.0, 0.0]] * 2),
                   n_segments, 2)
    return _concat([_disc(radius, height, True, n_segments, 0),
                    _disc(radius, 0.0, False, n_segments, 1), side])


def bowl_mesh(radius: float, height: float, wall: float, n_segments: int) -> Mesh:
    """
    Build a half-ellipsoid bowl on a flat foot: segments ``foot`` (planar) and ``surface``.

    The outer shell, rim and inner shell together are the one curved ``surface`` segment.
    """
    foot_radius = 0.45 * radius
    cut = np.arcsin(foot_radius / radius)
    depth = height / np.cos(cut)  # vertical semi-axis; cutting the foot leaves ``height``
    z_foot = depth * (1 - np.cos(cut))  # the foot plane, in ellipsoid coordinates
    rim_z = depth
    phi_out = np.linspace(cut, np.pi / 2, 14)
    outer = np.stack([radius * np.sin(phi_out), depth * (1 - np.cos(phi_out))], 1)
    outer_n = np.stack([np.sin(phi_out) / radius, -np.cos(phi_out) / depth], 1)
    inner_depth = depth - z_foot - max(wall, 0.004)
    phi_in = np.linspace(np.pi / 2, 0.0, 14)
    inner = np.stack([(radius - wall) * np.sin(phi_in),
                      rim_z - inner_depth * np.cos(phi_in)], 1)
    inner_n = np.stack([-np.sin(phi_in) / (radius - wall), np.cos(phi_in) / inner_depth], 1)
    rim = np.array([[radius, rim_z], [radius - wall, rim_z]])
    shift = np.array([0.0, z_foot])
    parts = [
        _disc(foot_radius, 0.0, False, n_segments, 0),
        revolve(outer - shift, outer_n, n_segments, 1),
        revolve(rim - shift, np.array([[0.0, 1.0]] * 2), n_segments, 1),
        revolve(inner - shift, inner_n, n_segments, 1),
    ]
    return _concat(parts)


def mug_mesh(radius: float, height: float, wall: float, n_segments: int) -> Mesh:
    """
    Build a mug with a ring handle on +x: segments ``bottom``, ``inner_bottom``, ``surface``.

    Outer wall, rim, inner wall and handle together are the one curved ``surface`` segment.
    """
    floor = max(wall, 0.006)
    inner = radius - wall
    parts = [
        _disc(radius, 0.0, False, n_segments, 0),
        _disc(inner, floor, True, n_segments, 1),
        revolve(np.array([[radius, 0.0], [radius, height]]), np.array([[1.0, 0.0]] * 2),
                n_segments, 2),
        revolve(np.array([[radius, height], [inner, height]]), np.array([[0.0, 1.0]] * 2),
                n_segments, 2),
        revolve(np.array([[inner, height], [inner, floor]]), np.array([[-1.0, 0.0]] * 2),
                n_segments, 2),
        _handle(radius, height, max(n_segments // 4, 8)),
    ]
    return _concat(parts)


def _handle(radius: float, height: float, n_tube: int) -> Mesh:
    """Build a torus section in the xz plane whose ends sink into the mug wall."""
    x_ring, ring, tube = mug_handle(radius, height)
    reach = np.arccos(np.clip((radius - tube - x_ring) / ring, -1.0, 1.0))
    beta = np.linspace(-reach, reach, 2 * n_tube)[:, None]
    gamma = np.linspace(0.0, 2 * np.pi, n_tube, endpoint=False)[None, :]
    centre = np.stack([x_ring + ring * np.cos(beta), 0 * beta, height / 2 + ring * np.sin(beta)],
                      -1)
    outward = np.stack([np.cos(beta), 0 * beta, np.sin(beta)], -1)
    side = np.array([0.0, 1.0, 0.0])
    normals = np.cos(gamma)[..., None] * outward + np.sin(gamma)[..., None] * side
    vertices = centre + tube * normals
    triangles = _grid_triangles(beta.shape[0], n_tube, wrap=True)
    return _part(vertices.reshape(-1, 3), normals.reshape(-1, 3), triangles, 2)


def object_mesh(obj: SceneObject, n_segments: int = 64) -> Mesh:
    """Return the tagged mesh of ``obj`` in its object frame."""
    s = obj.size_m
    if obj.kind == 'box':
        return box_mesh(*s)
    if obj.kind == 'cylinder':
        return cylinder_mesh(s[0], s[1], n_segments)
    if obj.kind == 'bowl':
        return bowl_mesh(s[0], s[1], s[2], n_segments)
    if obj.kind == 'mug':
        return mug_mesh(s[0], s[1], s[2], n_segments)
    if obj.kind == 'plane':
        return plane_mesh(*s)
    raise ValueError(f'unknown object kind {obj.kind!r}')
