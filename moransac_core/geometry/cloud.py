"""
RGB-D back-projection to point clouds with colour, normals and pixel indices.

Frames: every cloud is in the camera optical frame (x right, y down, z forward), metres.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from scipy.spatial import cKDTree

from moransac_core.jit import kernel

__all__ = [
    'GRID_DEPTH_TOLERANCE_M',
    'NORMAL_METHODS',
    'Cloud',
    'DepthImage',
    'backproject',
    'estimate_normals',
    'labels_to_image',
    'labels_to_image_grid',
    'nearest_sample_pixel',
    'rgbd_to_cloud',
    'sample_cloud',
    'valid_depth_mask',
    'valid_pixels',
    'valid_points',
]


@dataclass(frozen=True)
class DepthImage:
    """
    A full-resolution depth image and its pinhole intrinsics.

    Attributes
    ----------
    depth_m : (H, W) metres; 0 or non-finite = invalid.
    K : (3, 3) intrinsics.

    """

    depth_m: np.ndarray
    K: np.ndarray


@dataclass(frozen=True)
class Cloud:
    """
    A point cloud that remembers the image pixel of every point.

    Attributes
    ----------
    xyz : (N, 3) float32, camera optical frame, metres.
    rgb : (N, 3) float32 in [0, 1].
    normals : (N, 3) float32 unit vectors facing the camera (``n . xyz <= 0``).
    pixel_index : (N,) int64 flat index ``v * W + u`` into the source image.
    image_shape : (H, W) of the source image.
    source : The full-resolution depth and intrinsics the points came from, when known
        (the merge's free-space test walks it); None for a cloud without an image.

    """

    xyz: np.ndarray
    rgb: np.ndarray
    normals: np.ndarray
    pixel_index: np.ndarray
    image_shape: tuple[int, int]
    source: DepthImage | None = None

    def __len__(self) -> int:
        return int(self.xyz.shape[0])

    def subset(self, index: np.ndarray) -> Cloud:
        """Return the points at ``index`` (int array or boolean mask) as a new cloud."""
        return Cloud(
            self.xyz[index], self.rgb[index], self.normals[index],
            self.pixel_index[index], self.image_shape, self.source,
        )

    def features(self, use_rgb: bool = True) -> np.ndarray:
        """Return (N, 9) ``[xyz, rgb, normals]`` or (N, 6) ``[xyz, normals]`` float32."""
        parts = [self.xyz, self.rgb, self.normals] if use_rgb else [self.xyz, self.normals]
        return np.concatenate(parts, axis=1).astype(np.float32, copy=False)


def valid_depth_mask(depth_m: np.ndarray) -> np.ndarray:
    """Return the (H, W) mask of usable depth: finite and strictly positive."""
    return cast(np.ndarray, np.isfinite(depth_m) & (depth_m > 0))


def valid_pixels(depth_m: np.ndarray) -> np.ndarray:
    """
    Return the flat indices of the valid pixels of ``depth_m``.

    The flat indices ``v * W + u`` (N,) int64, ascending, of the valid pixels of ``depth_m``.
    """
    return np.flatnonzero(valid_depth_mask(depth_m).reshape(-1))


def valid_points(depth_m: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(pixel_index (N,), xyz (N, 3) float32)``: every valid pixel and its camera point."""
    pixels = valid_pixels(depth_m)
    return pixels, backproject(depth_m, K, pixels)


def backproject(depth_m: np.ndarray, K: np.ndarray, pixel_index: np.ndarray) -> np.ndarray:
    """Back-project pixels ``pixel_index`` (N,) of ``depth_m`` (H, W) through K to (N, 3)."""
    width = depth_m.shape[1]
    v, u = np.divmod(pixel_index, width)
    z = depth_m.reshape(-1)[pixel_index].astype(np.float64)
    x = (u - K[0, 2]) * z / K[0, 0]
    y = (v - K[1, 2]) * z / K[1, 1]
    return np.stack([x, y, z], axis=1).astype(np.float32)


def estimate_normals(xyz: np.ndarray, knn: int = 30) -> np.ndarray:
    """
    Estimate unit normals of (N, 3) points by PCA over ``knn`` neighbours (Open3D).

    Normals are oriented towards the camera at the origin. Returns (N, 3) float32.
    """
    import open3d as o3d

    if len(xyz) == 0:
        return np.zeros((0, 3), np.float32)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz.astype(np.float64)))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(max(3, min(knn, len(xyz)))))
    normals = np.asarray(pcd.normals, dtype=np.float32)
    flip = np.einsum('ij,ij->i', normals, xyz) > 0
    normals[flip] *= -1
    return normals


NORMAL_METHODS = ('image', 'open3d')
"""How :func:`rgbd_to_cloud` estimates normals. ``image``: PCA over a pixel window of the
full-resolution depth, gated by a 3-D ball (:mod:`~moransac_core.geometry.image_normals`,
no kd-tree); ``open3d``: PCA over the ``normals_knn`` nearest samples (Open3D's kd-tree)."""


def rgbd_to_cloud(
    rgb: np.ndarray,
    depth_m: np.ndarray,
    K: np.ndarray,
    *,
    normals_knn: int = 30,
    num_points: int | None = None,
    rng: np.random.Generator | None = None,
    normals: str = 'open3d',
) -> Cloud:
    """
    Build a cloud from colour (H, W, 3) uint8, depth (H, W) metres and intrinsics K (3, 3).

    Invalid depth (0 or NaN) is skipped. With ``num_points`` the valid pixels are first sampled
    uniformly without replacement (``rng``, seeded by the caller). Normals (``normals``, one
    of :data:`NORMAL_METHODS`) come from the depth image around each sample, or from the
    ``normals_knn`` nearest samples.
    """
    if normals not in NORMAL_METHODS:
        raise ValueError(f'normals must be one of {", ".join(NORMAL_METHODS)}, got {normals!r}')
    valid = valid_pixels(depth_m)
    if num_points is not None and len(valid) > num_points:
        rng = rng if rng is not None else np.random.default_rng(0)
        valid = np.sort(rng.choice(valid, size=num_points, replace=False))
    xyz = backproject(depth_m, K, valid)
    colours = rgb.reshape(-1, 3)[valid].astype(np.float32) / 255.0
    if normals == 'image':
        from moransac_core.geometry.image_normals import image_normals

        estimated = image_normals(np.where(valid_depth_mask(depth_m), depth_m, 0.0), K, valid)
    else:
        estimated = estimate_normals(xyz, normals_knn)
    return Cloud(xyz, colours, estimated, valid.astype(np.int64), tuple(depth_m.shape[:2]),
                 DepthImage(depth_m, np.asarray(K, dtype=np.float64)))


def sample_cloud(
    cloud: Cloud, num_points: int, rng: np.random.Generator, *, pad: bool = False,
) -> tuple[Cloud, np.ndarray]:
    """
    Sample ``num_points`` points uniformly without replacement.

    Returns the sample and its indices into ``cloud``. A smaller cloud is returned whole, or,
    with ``pad``, topped up by repeating random points so the sample has exactly
    ``num_points`` (for fixed-size network input).
    """
    n = len(cloud)
    if n > num_points:
        index = np.sort(rng.choice(n, size=num_points, replace=False))
    elif pad and n > 0:
        index = np.concatenate([np.arange(n), rng.integers(0, n, num_points - n)])
    else:
        index = np.arange(n)
    return cloud.subset(index), index


def labels_to_image(
    sample_xyz: np.ndarray,
    sample_labels: np.ndarray,
    full_xyz: np.ndarray,
    full_pixel_index: np.ndarray,
    image_shape: tuple[int, int],
) -> np.ndarray:
    """
    Give every valid pixel the label of its nearest sampled point (3-D distance).

    ``sample_xyz`` (n, 3) with ``sample_labels`` (n,), ``full_xyz`` (N, 3) the points of all
    valid pixels at ``full_pixel_index`` (N,). Returns (H, W) int32, 0 where depth is invalid.
    """
    image = np.zeros(image_shape[0] * image_shape[1], np.int32)
    if len(sample_xyz) and len(full_xyz):
        _, nearest = cKDTree(sample_xyz).query(full_xyz, k=1, workers=-1)
        image[full_pixel_index] = np.asarray(sample_labels, np.int32)[nearest]
    return image.reshape(image_shape)


GRID_DEPTH_TOLERANCE_M = 0.01
"""The grid label mapping keeps its image-nearest sample only within this depth of the pixel's
own; the rest fall back to the 3-D nearest sample."""


def labels_to_image_grid(
    depth_m: np.ndarray,
    K: np.ndarray,
    sample_pixel_index: np.ndarray,
    sample_xyz: np.ndarray,
    sample_labels: np.ndarray,
    tolerance_m: float = GRID_DEPTH_TOLERANCE_M,
    valid_points: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """
    Give every valid pixel a sample's label like :func:`labels_to_image`, via the image grid.

    :func:`labels_to_image` through the image grid: every valid pixel takes the label of the
    sample nearest to it *in the image* (a Euclidean distance transform of the sample
    pixels), when that sample's depth is within ``tolerance_m`` of the pixel's; the pixels
    across a depth edge from it (the image-nearest sample lies on another surface) take their
    3-D nearest sample, as :func:`labels_to_image` does for every pixel.

    ``depth_m`` (H, W) metres (0 / non-finite invalid), ``K`` (3, 3), the samples' flat pixels
    (n,), points (n, 3) and labels (n,); ``valid_points``, when the caller has them, the
    flat indices (N,) of all valid pixels (ascending) and their points (N, 3). Returns
    (H, W) int32, 0 where depth is invalid.
    """
    depth = np.asarray(depth_m, dtype=np.float64)
    shape = depth.shape
    valid = valid_depth_mask(depth)
    image = np.zeros(shape, np.int32)
    pixels = np.asarray(sample_pixel_index, np.int64)
    if not len(pixels) or not valid.any():
        return image
    is_sample = np.zeros(shape, bool)
    is_sample.reshape(-1)[pixels] = True
    slot = np.full(shape[0] * shape[1], -1, np.int64)
    slot[pixels] = np.arange(len(pixels))
    nearest = slot[nearest_sample_pixel(is_sample)]  # (H, W) sample of the image-nearest pixel
    sample_z = np.asarray(sample_xyz, dtype=np.float64)[:, 2]
    labels = np.asarray(sample_labels, np.int32)
    flat_valid = (valid_pixels(depth) if valid_points is None
                  else np.asarray(valid_points[0], np.int64))
    chosen = nearest.reshape(-1)[flat_valid]
    close = np.abs(sample_z[chosen] - depth.reshape(-1)[flat_valid]) <= tolerance_m
    out = image.reshape(-1)
    out[flat_valid[close]] = labels[chosen[close]]
    far = flat_valid[~close]
    if len(far):
        far_xyz = (backproject(depth, K, far) if valid_points is None
                   else np.asarray(valid_points[1])[~close])
        _, nearest_3d = cKDTree(sample_xyz).query(far_xyz, k=1, workers=-1)
        out[far] = labels[nearest_3d]
    return image


def nearest_sample_pixel(is_sample: np.ndarray) -> np.ndarray:
    """
    Return, for every pixel, the flat index of the nearest True pixel of ``is_sample``.

    The flat index ``v * W + u`` (H, W) int64 of the nearest True pixel of ``is_sample``
    (H, W) bool, at least one True, in Euclidean image distance (among equally near ones,
    any). Compiled (the separable exact transform of Felzenszwalb and Huttenlocher: a pass
    down every column, then the lower envelope of parabolas along every row) or, without
    numba, scipy's ``distance_transform_edt``: the same distances.
    """
    compiled = kernel(_build_feature_transform)
    if compiled is None:
        from scipy.ndimage import distance_transform_edt

        _, (near_v, near_u) = distance_transform_edt(~is_sample, return_indices=True)
        return cast(np.ndarray, near_v * is_sample.shape[1] + near_u)
    out = np.empty(is_sample.shape, np.int64)
    compiled(np.ascontiguousarray(is_sample), out)
    return out


def _build_feature_transform(numba: Any) -> Callable[..., None]:
    @numba.njit(cache=True)  # type: ignore[untyped-decorator]
    def feature_transform(is_sample: np.ndarray,
                          out: np.ndarray) -> None:  # pragma: no cover - compiled
        height, width = is_sample.shape
        # Down each column: the row of the nearest sample in that column (-1: none).
        row = np.full((height, width), -1, np.int64)
        for u in range(width):
            last = -1
            for v in range(height):
                if is_sample[v, u]:
                    last = v
                row[v, u] = last
            last = -1
            for v in range(height - 1, -1, -1):
                if is_sample[v, u]:
                    last = v
                if last >= 0 and (row[v, u] < 0 or last - v < v - row[v, u]):
                    row[v, u] = last
        # Along each row: the lower envelope of the parabolas (u - q)^2 + f(q).
        site = np.empty(width, np.int64)
        value = np.empty(width)
        start = np.empty(width + 1)
        for v in range(height):
            k = -1
            for q in range(width):
                if row[v, q] < 0:
                    continue
                f = float((row[v, q] - v) ** 2)
                if k < 0:
                    k = 0
                    site[0], value[0], start[0], start[1] = q, f, -np.inf, np.inf
                    continue
                s = ((f + q * q) - (value[k] + site[k] * site[k])) / (2.0 * (q - site[k]))
                while s <= start[k]:
                    k -= 1
                    s = ((f + q * q) - (value[k] + site[k] * site[k])) / (2.0 * (q - site[k]))
                k += 1
                site[k], value[k], start[k], start[k + 1] = q, f, s, np.inf
            if k < 0:  # no sample anywhere in the image
                for u in range(width):
                    out[v, u] = -1
                continue
            j = 0
            for u in range(width):
                while start[j + 1] < u:
                    j += 1
                out[v, u] = row[v, site[j]] * width + site[j]

    return cast(Callable[..., None], feature_transform)
