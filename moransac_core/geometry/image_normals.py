"""
Normals from the organised depth image: PCA over a pixel window, gated by a 3-D ball.

Open3D's normals (:func:`~moransac_core.geometry.cloud.estimate_normals`) build a kd-tree
over the sampled cloud and fit a plane to each point's 30 nearest samples. The frame is an
image, though: a point's 3-D neighbours are its pixel neighbours with a depth close to its
own. :func:`image_normals` fits the plane of each sample to the full-resolution pixels of a
``(2R + 1)²`` window around it (every ``stride``-th pixel), keeping those whose
back-projection lies within the ball of radius ``R z / f`` around the sample: the ball that
the window spans on a surface facing the camera. So a window that straddles the edge of a box
keeps the pixels of the sample's own surface only (the other surface is centimetres away in
depth), as a kNN ball does; the kd-tree is gone.

``R = 9`` px matches the neighbourhood of Open3D's 30 nearest neighbours on a 32768-point
sample of a 640x480 frame (30 samples at about one in nine valid pixels cover a disc of
radius 9 px), so the network sees normals of the same smoothness it was trained on.

The covariance of the kept pixels is accumulated about the sample (float64, no cancellation);
its eigenvector of the smallest eigenvalue is the normal, turned to face the camera
(``n . x <= 0``). A sample with fewer than three pixels in its ball faces the camera along its
ray.

Two implementations give one result (``test_image_normals.py`` holds them together):
:func:`image_normals_reference`, numpy over the window offsets with ``np.linalg.eigh``, and
a compiled kernel (:mod:`moransac_core.jit`: one loop over the samples, a closed-form 3x3
eigen-solver) that :func:`image_normals` runs when numba is installed (a dependency; without
it the reference runs, about 15x slower: some 600 ms for 32768 samples on 2 cores).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, cast

import numpy as np

from moransac_core.jit import kernel

__all__ = [
    'NORMALS_STRIDE_PX',
    'NORMALS_WINDOW_PX',
    'image_normals',
    'image_normals_reference',
]

NORMALS_WINDOW_PX = 9
"""Half-width R of the pixel window (and radius of the 3-D ball, ``R z / f``)."""

NORMALS_STRIDE_PX = 2
"""Every this-many-th pixel of the window enters the fit (100 of the 19x19 pixels)."""


def _check(depth_m: np.ndarray, K: np.ndarray, pixel_index: np.ndarray, window_px: int,
           stride_px: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    depth = np.asarray(depth_m, dtype=np.float64)
    if depth.ndim != 2:
        raise ValueError(f'depth_m must be (H, W), got shape {depth.shape}')
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0)
    camera = np.asarray(K, dtype=np.float64)
    if camera.shape != (3, 3):
        raise ValueError(f'K must be (3, 3), got {camera.shape}')
    pixels = np.asarray(pixel_index, np.int64)
    if pixels.ndim != 1 or (len(pixels) and (pixels.min() < 0 or pixels.max() >= depth.size)):
        raise ValueError(f'pixel_index must be (n,) flat pixels of the {depth.shape} image')
    if len(pixels) and not (depth.reshape(-1)[pixels] > 0).all():
        raise ValueError('pixel_index holds pixels without valid depth')
    if not (isinstance(window_px, int) and window_px >= 1):
        raise ValueError(f'window_px must be an int >= 1, got {window_px!r}')
    if not (isinstance(stride_px, int) and 1 <= stride_px <= window_px):
        raise ValueError(f'stride_px must be an int in [1, window_px], got {stride_px!r}')
    return depth, camera, pixels


def _offsets(window_px: int, stride_px: int) -> np.ndarray:
    steps = np.arange(-window_px, window_px + 1, stride_px)
    steps = steps - steps[np.argmin(np.abs(steps))]  # the sample's own pixel is on the grid
    steps = steps[np.abs(steps) <= window_px]
    dv, du = np.meshgrid(steps, steps, indexing='ij')
    return np.stack([dv.reshape(-1), du.reshape(-1)], axis=1)


def _face_camera(normals: np.ndarray, points: np.ndarray) -> np.ndarray:
    flip = np.einsum('ij,ij->i', normals, points) > 0
    normals[flip] *= -1
    return normals


def image_normals_reference(depth_m: np.ndarray, K: np.ndarray, pixel_index: np.ndarray,
                            window_px: int = NORMALS_WINDOW_PX,
                            stride_px: int = NORMALS_STRIDE_PX) -> np.ndarray:
    """
    Compute the samples' unit normals in numpy: the reference of :func:`image_normals`.

    Unit normals (n, 3) float32 of the samples at ``pixel_index`` (n,) of ``depth_m`` (H, W)
    metres through ``K`` (3, 3): numpy over the window's offsets, ``np.linalg.eigh`` per
    sample. The reference of :func:`image_normals`.
    """
    depth, camera, pixels = _check(depth_m, K, pixel_index, window_px, stride_px)
    height, width = depth.shape
    fx, fy, cx, cy = camera[0, 0], camera[1, 1], camera[0, 2], camera[1, 2]
    v0, u0 = np.divmod(pixels, width)
    z0 = depth.reshape(-1)[pixels]
    centre = np.stack([(u0 - cx) * z0 / fx, (v0 - cy) * z0 / fy, z0], axis=1)
    ball = (window_px * z0 / fx) ** 2
    count = np.zeros(len(pixels))
    first = np.zeros((len(pixels), 3))
    second = np.zeros((len(pixels), 3, 3))
    for dv, du in _offsets(window_px, stride_px):
        v, u = v0 + dv, u0 + du
        inside = (v >= 0) & (v < height) & (u >= 0) & (u < width)
        z = np.where(inside, depth[np.clip(v, 0, height - 1), np.clip(u, 0, width - 1)], 0.0)
        offset = np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], axis=1) - centre
        kept = (z > 0) & (np.einsum('ij,ij->i', offset, offset) <= ball)
        offset[~kept] = 0.0
        count += kept
        first += offset
        second += offset[:, :, None] * offset[:, None, :]
    normals = -centre / np.linalg.norm(centre, axis=1, keepdims=True)
    fit = count >= 3
    mean = first[fit] / count[fit, None]
    covariance = second[fit] / count[fit, None, None] - mean[:, :, None] * mean[:, None, :]
    normals[fit] = np.linalg.eigh(covariance)[1][:, :, 0]
    return _face_camera(normals, centre).astype(np.float32)


def _build(numba: Any) -> Callable[..., None]:
    """
    Build the compiled twin of :func:`image_normals_reference`.

    The compiled twin of :func:`image_normals_reference` (:func:`moransac_core.jit.kernel`).
    """

    @numba.njit(cache=True)  # type: ignore[untyped-decorator]
    def normals_kernel(depth: np.ndarray, fx: float, fy: float, cx: float, cy: float,
                       pixels: np.ndarray, offsets: np.ndarray, window_px: int,
                       out: np.ndarray) -> None:  # pragma: no cover - compiled
        height, width = depth.shape
        for s in range(len(pixels)):
            v0, u0 = pixels[s] // width, pixels[s] % width
            z0 = depth[v0, u0]
            x0, y0 = (u0 - cx) * z0 / fx, (v0 - cy) * z0 / fy
            ball = (window_px * z0 / fx) ** 2
            n = 0.0
            sx = sy = sz = 0.0
            sxx = sxy = sxz = syy = syz = szz = 0.0
            for i in range(len(offsets)):
                v, u = v0 + offsets[i, 0], u0 + offsets[i, 1]
                if v < 0 or v >= height or u < 0 or u >= width:
                    continue
                z = depth[v, u]
                if not z > 0:
                    continue
                x = (u - cx) * z / fx - x0
                y = (v - cy) * z / fy - y0
                dz = z - z0
                if x * x + y * y + dz * dz > ball:
                    continue
                n += 1.0
                sx += x
                sy += y
                sz += dz
                sxx += x * x
                sxy += x * y
                sxz += x * dz
                syy += y * y
                syz += y * dz
                szz += dz * dz
            norm0 = np.sqrt(x0 * x0 + y0 * y0 + z0 * z0)
            nx, ny, nz = -x0 / norm0, -y0 / norm0, -z0 / norm0
            if n >= 3:
                mx, my, mz = sx / n, sy / n, sz / n
                a00, a01, a02 = sxx / n - mx * mx, sxy / n - mx * my, sxz / n - mx * mz
                a11, a12, a22 = syy / n - my * my, syz / n - my * mz, szz / n - mz * mz
                # Smallest eigenvalue in closed form (trigonometric solution of the cubic).
                off = a01 * a01 + a02 * a02 + a12 * a12
                q = (a00 + a11 + a22) / 3.0
                b00, b11, b22 = a00 - q, a11 - q, a22 - q
                p = np.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * off) / 6.0)
                if p > 0.0:
                    det = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02)
                           + a02 * (a01 * a12 - b11 * a02))
                    r = min(1.0, max(-1.0, det / (2.0 * p * p * p)))
                    smallest = q + 2.0 * p * np.cos(np.arccos(r) / 3.0 + 2.0 * np.pi / 3.0)
                    # Its eigenvector: the longest cross product of two rows of A - λ I.
                    r0x, r0y, r0z = a00 - smallest, a01, a02
                    r1x, r1y, r1z = a01, a11 - smallest, a12
                    r2x, r2y, r2z = a02, a12, a22 - smallest
                    best = -1.0
                    for pair in range(3):
                        if pair == 0:
                            ax, ay, az, bx, by, bz = r0x, r0y, r0z, r1x, r1y, r1z
                        elif pair == 1:
                            ax, ay, az, bx, by, bz = r0x, r0y, r0z, r2x, r2y, r2z
                        else:
                            ax, ay, az, bx, by, bz = r1x, r1y, r1z, r2x, r2y, r2z
                        cxp, cyp, czp = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
                        length = cxp * cxp + cyp * cyp + czp * czp
                        if length > best:
                            best, nx, ny, nz = length, cxp, cyp, czp
                    length = np.sqrt(best)
                    if length > 0.0:
                        nx, ny, nz = nx / length, ny / length, nz / length
                    else:
                        nx, ny, nz = -x0 / norm0, -y0 / norm0, -z0 / norm0
            if nx * x0 + ny * y0 + nz * z0 > 0:
                nx, ny, nz = -nx, -ny, -nz
            out[s, 0], out[s, 1], out[s, 2] = nx, ny, nz

    return cast(Callable[..., None], normals_kernel)


def image_normals(depth_m: np.ndarray, K: np.ndarray, pixel_index: np.ndarray,
                  window_px: int = NORMALS_WINDOW_PX,
                  stride_px: int = NORMALS_STRIDE_PX) -> np.ndarray:
    """
    Compute the unit normals, facing the camera, of the samples at ``pixel_index``.

    Unit normals (n, 3) float32, facing the camera, of the samples at ``pixel_index`` (n,)
    (flat ``v * W + u``, valid depth) of ``depth_m`` (H, W) metres through ``K`` (3, 3).

    See the module docstring; the compiled kernel where numba is installed, else
    :func:`image_normals_reference`.
    """
    compiled = kernel(_build)
    if compiled is None:
        return image_normals_reference(depth_m, K, pixel_index, window_px, stride_px)
    depth, camera, pixels = _check(depth_m, K, pixel_index, window_px, stride_px)
    out = np.zeros((len(pixels), 3))
    if len(pixels):
        compiled(depth, float(camera[0, 0]), float(camera[1, 1]), float(camera[0, 2]),
               float(camera[1, 2]), pixels, _offsets(window_px, stride_px).astype(np.int64),
               int(window_px), out)
    return out.astype(np.float32)
