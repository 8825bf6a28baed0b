"""
SuctionNet-1Billion's training-free "normal STD" baseline.

It is the ``suctionnet-normal-std`` picker of the grasp benchmark.

What the released baseline (graspnet/suctionnet-baseline, ``normal_std/policy.py`` and
``inference.py``) does, and what is done here:

1. The candidate region is the bounding box of the scene's object mask (GraspNet's label
   image, ground truth) intersected with valid depth. Here: the bounding box of
   ``frame.objects > 0`` (the synthetic ground truth), as in the original; the table inside
   that box stays a candidate, because the baseline does not know the table.
2. Per-pixel normals of the back-projected cloud by PCA over 224 nearest neighbours (Open3D),
   oriented towards the camera. Here: PCA over the 15 x 15 pixel window (225 points) of the
   organised cloud, from box-filtered moments: the same neighbourhood size, about 1 s for the
   whole pick of a 640 x 480 frame here where Open3D's 224-neighbour normals alone take 14 s;
   it mixes surfaces across depth edges a little more than a 3-D neighbourhood does, which
   only raises the spread there.
3. The score: the per-channel standard deviation of the normal map in a 25 x 25 window
   (reflecting borders), averaged over the three channels; ``1 - std / max(std)``, 0
   outside the region.
4. The score map is smoothed with a 15 x 15 mean filter (zero padding); the original then
   keeps the best pixel of each 10 x 10 cell and ranks them. A robot takes the top one, so
   here the best-scored valid pixel is picked, approached along its normal (into the
   surface). The original can rank a pixel without depth; this one skips such pixels.

Window sizes are the original's at the original camera's focal length (GraspNet's Kinect at
1280 x 720, fx = 631.5 px), scaled by ``fx / 631.5`` for other cameras (a D435 at 640 x 480
has about the same angular resolution: 15, 25 and 15 px again).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import cast

import numpy as np

from moransac_core.config_checks import fail, is_int
from moransac_core.io.frames import Frame

__all__ = [
    'METHOD', 'REFERENCE_FX_PX', 'REGIONS', 'NormalStdConfig', 'NormalStdPick', 'NormalStdResult',
    'normal_std_scores', 'organised_points', 'pick_normal_std', 'window_normals',
]

METHOD = 'suctionnet-normal-std'
"""The baseline's method name (``moransac grasp-bench --methods``, ``moransac grasp --method``)."""

REFERENCE_FX_PX = 631.5
"""Focal length of the camera the original windows were tuned on (GraspNet Kinect, 1280x720)."""

REGIONS = ('object_bbox', 'image')
"""``object_bbox``: the original's ground-truth object bounding box; ``image``: everything."""


@dataclass(frozen=True)
class NormalStdConfig:
    """
    Window sizes of the baseline, in pixels at ``REFERENCE_FX_PX`` (scaled to the frame).

    Attributes
    ----------
    normal_window_px : side of the PCA window of the normals (the original's 224 neighbours).
    std_window_px : side of the standard-deviation window.
    smooth_window_px : side of the mean filter on the score map.
    region : one of ``REGIONS``.

    """

    normal_window_px: int = 15
    std_window_px: int = 25
    smooth_window_px: int = 15
    region: str = 'object_bbox'

    def __post_init__(self) -> None:
        for name in ('normal_window_px', 'std_window_px', 'smooth_window_px'):
            value = getattr(self, name)
            if not (is_int(value) and 3 <= value <= 201 and value % 2 == 1):
                fail(self, name, 'an odd int in [3, 201]')
        if self.region not in REGIONS:
            fail(self, 'region', f'one of {", ".join(REGIONS)}')


@dataclass(frozen=True)
class NormalStdResult:
    """
    Score map and normals of one frame (camera frame).

    Attributes
    ----------
    score : (H, W) float64 smoothed score in [0, 1], 0 outside the region.
    normals : (H, W, 3) float64 unit normals facing the camera, 0 outside the region.
    points : (H, W, 3) float64 back-projected points (0 where depth is invalid).
    region : (H, W) bool candidate pixels (in the region, valid depth).

    """

    score: np.ndarray
    normals: np.ndarray
    points: np.ndarray
    region: np.ndarray


def _scaled_window(size_px: int, fx_px: float) -> int:
    scaled = size_px * fx_px / REFERENCE_FX_PX
    return max(3, 2 * round((scaled - 1) / 2) + 1)


def organised_points(depth_m: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Back-project every pixel of ``depth_m`` (H, W) to (H, W, 3) camera-frame points."""
    height, width = depth_m.shape
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    z = depth_m.astype(np.float64)
    return np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], axis=-1)


def window_normals(points: np.ndarray, mask: np.ndarray, window_px: int) -> np.ndarray:
    """
    PCA normals (H, W, 3) of the masked points in each ``window_px`` square, facing the camera.

    Each pixel's normal is the eigenvector of the smallest eigenvalue of the covariance of
    the masked points of its window (box-filtered first and second moments); 0 where the
    pixel is not masked or its window holds fewer than 3 points.
    """
    from scipy.ndimage import uniform_filter

    weight = mask.astype(np.float64)
    shift = points[mask].mean(axis=0) if mask.any() else np.zeros(3)
    p = (points - shift) * weight[..., None]

    def box(image: np.ndarray) -> np.ndarray:
        return cast(np.ndarray, uniform_filter(image, size=window_px, mode='constant', cval=0.0))

    count = box(weight)
    safe = np.maximum(count, 1e-12)
    mean = np.stack([box(p[..., i]) for i in range(3)], axis=-1) / safe[..., None]
    cov = np.empty((*mask.shape, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            cov[..., i, j] = cov[..., j, i] = (box(p[..., i] * p[..., j]) / safe
                                               - mean[..., i] * mean[..., j])
    usable = mask & (count * window_px**2 >= 2.5)
    normals = np.zeros(points.shape)
    if usable.any():
        _, vectors = np.linalg.eigh(cov[usable])
        n = vectors[:, :, 0]
        n[n[:, 2] > 0] *= -1  # towards the camera, as the original orients to (0, 0, -1)
        normals[usable] = n
    return normals


def _std_filter(image: np.ndarray, window_px: int) -> np.ndarray:
    from scipy.ndimage import uniform_filter

    mean = uniform_filter(image, size=window_px, mode='reflect')
    mean_sq = uniform_filter(image * image, size=window_px, mode='reflect')
    return cast(np.ndarray, np.sqrt(np.abs(mean_sq - mean * mean)))


def normal_std_scores(frame: Frame, config: NormalStdConfig = NormalStdConfig(),
                      ) -> NormalStdResult:
    """Return the baseline's score map, normals and candidate region of ``frame``."""
    from scipy.ndimage import uniform_filter

    depth = frame.depth_m
    valid = np.isfinite(depth) & (depth > 0)
    region = valid.copy()
    if config.region == 'object_bbox':
        if frame.objects is None:
            raise ValueError('region object_bbox needs the ground-truth objects of the frame')
        rows, cols = np.nonzero(frame.objects > 0)
        box = np.zeros_like(valid)
        if len(rows):
            box[rows.min():rows.max() + 1, cols.min():cols.max() + 1] = True
        region &= box
    fx = float(frame.K[0, 0])
    points = organised_points(np.where(valid, depth, 0.0), frame.K)
    normals = window_normals(points, region, _scaled_window(config.normal_window_px, fx))
    spread = np.stack([_std_filter(normals[..., i], _scaled_window(config.std_window_px, fx))
                       for i in range(3)], axis=-1).mean(axis=-1)
    top = float(spread.max())
    heat = 1.0 - spread / top if top > 0 else np.ones_like(spread)
    heat[~region] = 0.0
    score = uniform_filter(heat, size=_scaled_window(config.smooth_window_px, fx),
                           mode='constant', cval=0.0)
    return NormalStdResult(score, normals, points, region)


@dataclass(frozen=True)
class NormalStdPick:
    """The baseline's choice: ``point`` (3,) and ``normal`` (3,) towards the camera, pixel."""

    point: np.ndarray
    normal: np.ndarray
    pixel: tuple[int, int]
    score: float


def pick_normal_std(frame: Frame, config: NormalStdConfig = NormalStdConfig(),
                    ) -> tuple[NormalStdPick | None, str, float]:
    """
    Return the best-scored candidate pixel of ``frame``, or None with the reason.

    Returns ``(pick, reason, seconds)``; ``pick.normal`` faces the camera, so the approach
    is ``-pick.normal``.
    """
    start = time.perf_counter()
    result = normal_std_scores(frame, config)
    candidates = result.region & (np.linalg.norm(result.normals, axis=-1) > 0.5)
    if not candidates.any():
        return None, 'no valid pixel in the region', time.perf_counter() - start
    score = np.where(candidates, result.score, -np.inf)
    v, u = np.unravel_index(int(np.argmax(score)), score.shape)
    pick = NormalStdPick(result.points[v, u].copy(), result.normals[v, u].copy(),
                         (int(v), int(u)), float(result.score[v, u]))
    return pick, '', time.perf_counter() - start

