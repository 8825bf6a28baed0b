"""Normals from the depth image (issue 13): the compiled kernel, its reference, the geometry."""

from __future__ import annotations

import numpy as np
import pytest

from moransac_core.geometry.cloud import rgbd_to_cloud
from moransac_core.geometry.image_normals import image_normals, image_normals_reference
from moransac_core.io.datasets import DEMO_FRAMES, load_png_pair
from moransac_core.jit import NO_JIT_ENV

F_PX = 500.0


def _angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.einsum('ij,ij->i', a, b), -1.0, 1.0)))


def _tilted_plane(height: int = 90, width: int = 120) -> tuple[np.ndarray, np.ndarray,
                                                               np.ndarray]:
    """Exact depth of the plane n . x + d = 0 (tilted 30 degrees about x), K, and n."""
    K = np.array([[F_PX, 0, width / 2], [0, F_PX, height / 2], [0, 0, 1]])
    normal = np.array([0.0, -np.sin(np.radians(30)), -np.cos(np.radians(30))])
    d = 0.7 * np.cos(np.radians(30))
    v, u = np.mgrid[0:height, 0:width]
    ray = np.stack([(u - K[0, 2]) / F_PX, (v - K[1, 2]) / F_PX, np.ones(u.shape)], axis=-1)
    depth = -d / (ray @ normal)  # z of the ray's hit: z (n . ray) + d = 0
    return depth, K, normal


def _lab_frame():
    return load_png_pair(DEMO_FRAMES / '0002-color.png', DEMO_FRAMES / '0002-depth.png',
                         DEMO_FRAMES / 'camera_params.json')


def test_a_tilted_plane_gets_its_exact_normal_facing_the_camera() -> None:
    depth, K, normal = _tilted_plane()
    pixels = np.arange(depth.size)[::7]
    normals = image_normals(depth, K, pixels)
    assert normals.shape == (len(pixels), 3) and normals.dtype == np.float32
    assert _angles_deg(normals, np.tile(normal, (len(pixels), 1))).max() < 0.05


def test_samples_beside_a_box_edge_keep_their_own_surface() -> None:
    # A 6 cm box on a table: the windows of samples along the box's edge straddle it, and
    # the 3-D ball keeps only the sample's own surface. Both surfaces face the camera.
    height, width = 80, 120
    K = np.array([[F_PX, 0, width / 2], [0, F_PX, height / 2], [0, 0, 1]])
    depth = np.full((height, width), 0.8)
    depth[:, 60:] = 0.74
    v, u = np.mgrid[10:70, 54:66]
    pixels = (v * width + u).reshape(-1)
    normals = image_normals(depth, K, pixels)
    assert _angles_deg(normals, np.tile([0.0, 0.0, -1.0], (len(pixels), 1))).max() < 0.05
    # Every pixel of the window (stride 1) instead of every second: the same.
    wide = image_normals(depth, K, pixels, window_px=9, stride_px=1)
    assert _angles_deg(wide, normals).max() < 0.05


def test_a_sample_alone_in_its_ball_faces_the_camera_along_its_ray() -> None:
    depth = np.zeros((40, 40))
    depth[20, 20] = 0.9
    K = np.array([[F_PX, 0, 10.0], [0, F_PX, 30.0], [0, 0, 1]])
    normal = image_normals(depth, K, np.array([20 * 40 + 20]))[0]
    point = np.array([(20 - 10.0) * 0.9 / F_PX, (20 - 30.0) * 0.9 / F_PX, 0.9])
    assert np.allclose(normal, -point / np.linalg.norm(point), atol=1e-6)


def test_the_compiled_kernel_equals_the_numpy_reference_on_a_real_frame() -> None:
    frame = _lab_frame()
    cloud = rgbd_to_cloud(frame.rgb, frame.depth_m, frame.K, num_points=6000,
                          rng=np.random.default_rng(0), normals='image')
    reference = image_normals_reference(frame.depth_m, frame.K, cloud.pixel_index)
    # Up to sign where the normal is perpendicular to the ray (n . x = 0 exactly: the
    # kept pixels lie on one line through the camera, e.g. a one-pixel-wide sliver).
    # Both are float32 unit vectors: equal to about 0.03 degrees.
    cosine = np.abs(np.einsum('ij,ij->i', cloud.normals.astype(np.float64), reference))
    assert cosine.min() > np.cos(np.radians(0.1))
    same_side = np.einsum('ij,ij->i', cloud.normals, reference) > 0
    assert same_side.mean() > 0.999


def test_without_numba_the_reference_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    depth, K, _ = _tilted_plane(40, 50)
    pixels = np.arange(depth.size)[::5]
    monkeypatch.setenv(NO_JIT_ENV, '1')
    assert np.array_equal(image_normals(depth, K, pixels),
                          image_normals_reference(depth, K, pixels))


def test_image_normals_agree_with_open3d_on_a_real_frame() -> None:
    # Not equal (a pixel window against the 30 nearest samples), but the same surfaces: the
    # network was trained on Open3D's.
    frame = _lab_frame()
    kwargs = {'num_points': 32768, 'rng': np.random.default_rng(0)}
    image = rgbd_to_cloud(frame.rgb, frame.depth_m, frame.K, normals='image', **kwargs)
    kwargs['rng'] = np.random.default_rng(0)
    o3d = rgbd_to_cloud(frame.rgb, frame.depth_m, frame.K, normals='open3d', **kwargs)
    assert np.array_equal(image.pixel_index, o3d.pixel_index)
    angles = _angles_deg(image.normals, o3d.normals)
    assert np.median(angles) < 5.0
    assert np.mean(angles < 15.0) > 0.85
    assert (np.einsum('ij,ij->i', image.normals, image.xyz) <= 1e-6).all()


@pytest.mark.parametrize(('call', 'message'), [
    (lambda d, K: image_normals(d[0], K, np.array([0])), 'depth_m must be'),
    (lambda d, K: image_normals(d, K[:2], np.array([0])), 'K must be'),
    (lambda d, K: image_normals(d, K, np.array([10**6])), 'pixel_index must be'),
    (lambda d, K: image_normals(np.zeros_like(d), K, np.array([3])), 'without valid depth'),
    (lambda d, K: image_normals(d, K, np.array([0]), window_px=0), 'window_px'),
    (lambda d, K: image_normals(d, K, np.array([0]), stride_px=20), 'stride_px'),
    (lambda d, K: rgbd_to_cloud(np.zeros((*d.shape, 3), np.uint8), d, K, normals='grid'),
     'normals must be one of'),
])
def test_bad_input_is_refused_in_one_line(call, message: str) -> None:
    depth, K, _ = _tilted_plane(20, 30)
    with pytest.raises(ValueError, match=message):
        call(depth, K)
