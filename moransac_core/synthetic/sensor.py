"""
A RealSense-D435-like depth sensor model applied to exact ray-cast depth.

In order: axial noise ``sigma(z, theta)`` (white plus a spatially correlated share), flying
pixels and holes at depth edges (found as jumps in disparity), holes at grazing incidence,
the stereo shadow, random speckle holes, the valid range, and quantization to the depth unit.
All functions are pure NumPy on (H, W) images.
"""

from __future__ import annotations

from functools import lru_cache
from typing import cast

import numpy as np

from moransac_core.synthetic.config import SyntheticConfig

__all__ = [
    'apply_depth_sensor', 'axial_sigma_m', 'correlated_noise', 'depth_edges', 'incidence_cosine',
    'pixel_rays', 'stereo_visible',
]


def incidence_cosine(normals_cam: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Cosine (H, W) between camera-facing normals (H, W, 3) and the rays back to the camera."""
    rays = pixel_rays(K, normals_cam.shape[:2], unit=True)
    return cast('np.ndarray', np.clip(-np.einsum('hwc,hwc->hw', normals_cam, rays), 0.0, 1.0))


def pixel_rays(K: np.ndarray, shape: tuple[int, int], unit: bool = False) -> np.ndarray:
    """
    Return (H, W, 3) float32 camera-frame rays ``K^-1 [u, v, 1]``, read-only (cached).

    The rays have z-component 1, or unit length with ``unit``.
    """
    return _pixel_rays(tuple(np.asarray(K, np.float64).ravel()), tuple(shape), unit)


@lru_cache(maxsize=8)
def _pixel_rays(K_flat: tuple[float, ...], shape: tuple[int, int], unit: bool) -> np.ndarray:
    height, width = shape
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    pixels = np.stack([u, v, np.ones_like(u)], axis=-1)
    rays = pixels @ np.linalg.inv(np.reshape(K_flat, (3, 3))).T
    if unit:
        rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    rays = rays.astype(np.float32)
    rays.flags.writeable = False
    return rays


def axial_sigma_m(depth_m: np.ndarray, incidence_rad: np.ndarray, config: SyntheticConfig,
                  ) -> np.ndarray:
    """
    Return the standard deviation (metres) of the depth noise at depth ``z``, incidence ``theta``.

    ``base + quadratic * max(z - z_ref, 0)^2 + angle / sqrt(z) * theta^2 / (pi/2 - theta)^2``;
    theta is clipped at 80 degrees, where grazing holes take over.
    """
    z = np.maximum(depth_m, 1e-3)
    theta = np.minimum(incidence_rad, np.deg2rad(80.0))
    quadratic = np.maximum(z - config.noise_reference_depth_m, 0.0) ** 2
    angle_term = theta**2 / (np.pi / 2 - theta) ** 2 / np.sqrt(z)
    sigma: np.ndarray = (config.noise_base_m + config.noise_quadratic_per_m * quadratic
                         + config.noise_angle_m * angle_term)
    return sigma


def correlated_noise(shape: tuple[int, int], length_px: float, rng: np.random.Generator,
                     ) -> np.ndarray:
    """Unit-variance Gaussian noise (H, W) float32, correlated over about ``length_px`` pixels."""
    rows, cols = _interpolation_matrices(tuple(shape), float(length_px))
    coarse = rng.standard_normal((rows.shape[1], cols.shape[1]), dtype=np.float32)
    field = rows @ coarse @ cols.T  # bilinear upsampling
    return cast('np.ndarray', (field - field.mean()) / max(float(field.std()), 1e-9))


@lru_cache(maxsize=4)
def _interpolation_matrices(shape: tuple[int, int], length_px: float,
                            ) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation matrices (H, h) and (W, w) from a grid of spacing ``length_px``."""
    out = []
    for size in shape:
        coarse = int(np.ceil(size / length_px)) + 2
        position = np.arange(size) / length_px
        low = np.floor(position).astype(int)
        frac = (position - low).astype(np.float32)
        matrix = np.zeros((size, coarse), np.float32)
        matrix[np.arange(size), low] = 1 - frac
        matrix[np.arange(size), low + 1] = frac
        out.append(matrix)
    return out[0], out[1]


def depth_edges(depth_m: np.ndarray, fx_px: float, baseline_m: float, jump_px: float,
                ) -> np.ndarray:
    """
    Mark pixels at depth discontinuities: |second difference of disparity| above ``jump_px``.

    Disparity ``fx * b / z`` (0 where depth is 0) is affine along a plane's image, so slanted
    planes and creases stay unmarked while both sides of an occlusion edge are marked.
    """
    disparity = np.where(depth_m > 0, fx_px * baseline_m / np.maximum(depth_m, 1e-6), 0.0)
    edge = np.zeros(depth_m.shape, bool)
    second_x = np.abs(disparity[:, :-2] - 2 * disparity[:, 1:-1] + disparity[:, 2:])
    second_y = np.abs(disparity[:-2] - 2 * disparity[1:-1] + disparity[2:])
    edge[:, 1:-1] |= second_x > jump_px
    edge[1:-1] |= second_y > jump_px
    return edge & (depth_m > 0)


def stereo_visible(depth_m: np.ndarray, fx_px: float, baseline_m: float) -> np.ndarray:
    """
    Pixels (H, W) the right imager, ``baseline_m`` along camera +x, also sees (z-buffer test).

    A left-image pixel u with disparity d lands at ``u - d`` in the right image; it is hidden
    when any pixel to its right lands at or left of that (it is nearer). This leaves the
    D435's invalid band on the left of foreground objects. Pixels without depth count as far.
    The image-wide left band of a raw D435 depth image is not modelled: after alignment to the
    colour camera (whose intrinsics these are) it lies mostly outside the view.
    """
    width = depth_m.shape[1]
    disparity = np.where(depth_m > 0, fx_px * baseline_m / np.maximum(depth_m, 1e-6), 0.0)
    right_u = np.arange(width, dtype=np.float32) - disparity.astype(np.float32)
    nearest_after = np.full_like(right_u, np.inf)
    nearest_after[:, :-1] = np.minimum.accumulate(right_u[:, :0:-1], axis=1)[:, ::-1]
    return right_u < nearest_after


def _farthest_neighbour_depth(depth_m: np.ndarray, index: np.ndarray) -> np.ndarray:
    """For flat pixel ``index`` (n,), the valid 4-neighbour depth that differs most."""
    height, width = depth_m.shape
    flat = depth_m.ravel()
    v, u = np.divmod(index, width)
    neighbours = np.stack([
        flat[np.maximum(v - 1, 0) * width + u], flat[np.minimum(v + 1, height - 1) * width + u],
        flat[v * width + np.maximum(u - 1, 0)], flat[v * width + np.minimum(u + 1, width - 1)],
    ])  # (4, n)
    own = flat[index]
    neighbours = np.where(neighbours > 0, neighbours, own)
    pick = np.abs(neighbours - own).argmax(axis=0)
    return cast('np.ndarray', neighbours[pick, np.arange(len(index))])


def apply_depth_sensor(
    depth_m: np.ndarray,
    cos_incidence: np.ndarray,
    K: np.ndarray,
    rng: np.random.Generator,
    config: SyntheticConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """
    Turn exact depth (H, W) into sensor depth; returns ``(depth_m, flying)``.

    ``cos_incidence`` (H, W) is the cosine between the surface normal and the ray back to the
    camera. ``flying`` (H, W) bool marks valid pixels whose depth was mixed across an edge.
    Invalid output depth is 0.
    """
    shape = depth_m.shape
    valid = depth_m > 0
    incidence = np.arccos(np.clip(cos_incidence, 0.0, 1.0))

    sigma = axial_sigma_m(depth_m, incidence, config).astype(np.float32)
    share = config.noise_correlated_fraction
    unit = np.sqrt(1 - share) * rng.standard_normal(shape, dtype=np.float32)
    unit += np.sqrt(share) * correlated_noise(shape, config.noise_correlation_px, rng)
    noisy = depth_m + sigma * unit

    edge = depth_edges(depth_m, float(K[0, 0]), config.stereo_baseline_m,
                       config.edge_disparity_jump_px)
    draw = rng.random(shape, dtype=np.float32)
    hole = edge & (draw < config.edge_hole_probability)
    p_fly = config.edge_hole_probability + (1 - config.edge_hole_probability) * (
        config.flying_pixel_probability)
    flying = edge & ~hole & (draw < p_fly)
    index = np.flatnonzero(flying)
    far = _farthest_neighbour_depth(depth_m, index)
    mix = rng.uniform(0.15, 0.85, size=len(index)).astype(np.float32)
    own = depth_m.ravel()[index]
    np.put(noisy, index, own + mix * (far - own) + sigma.ravel()[index] * unit.ravel()[index])

    start = np.deg2rad(config.grazing_hole_start_deg)
    full = np.deg2rad(config.grazing_hole_full_deg)
    p_grazing = np.clip((incidence - start) / (full - start), 0.0, 1.0)
    hole |= rng.random(shape, dtype=np.float32) < p_grazing
    if config.stereo_shadow:
        hole |= ~stereo_visible(depth_m, float(K[0, 0]), config.stereo_baseline_m)
    hole |= rng.random(shape, dtype=np.float32) < config.speckle_hole_probability

    out = np.round(noisy / config.depth_unit_m) * config.depth_unit_m
    bad = hole | ~valid | (out < config.depth_min_m) | (out > config.depth_max_m)
    out[bad] = 0.0
    return out.astype(np.float32), flying & ~bad
