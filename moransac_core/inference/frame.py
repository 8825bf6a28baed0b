"""Frame-level segmentation: RGB-D frame -> sampled 9-D cloud -> plane segmenter -> label image."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from moransac_core.config_checks import check_limits, limited
from moransac_core.geometry.cloud import (
    NORMAL_METHODS,
    Cloud,
    labels_to_image_grid,
    rgbd_to_cloud,
    valid_points,
)
from moransac_core.inference.segmenter import PlaneSegmenter
from moransac_core.io.frames import Frame

__all__ = ['FrameResult', 'PipelineConfig', 'PreparedCloud', 'prepare_cloud', 'segment_frame']


@dataclass(frozen=True)
class PipelineConfig:
    """
    How a frame becomes the cloud a segmenter sees.

    Attributes
    ----------
    num_points : points sampled uniformly from the valid pixels (the paper uses 32768).
    normals_knn : neighbours of the PCA normal estimate of ``normals: open3d``, on the sample.
    seed : seed of the pixel sampling; the same seed and frame give the same cloud.
    normals : how normals are estimated (``image``: from the depth image around each
        sample, without a kd-tree; ``open3d``: Open3D's PCA over the ``normals_knn``
        nearest samples; :data:`~moransac_core.geometry.cloud.NORMAL_METHODS`).

    """

    num_points: int = limited(32768, low=64, high=1_000_000, integer=True)
    normals_knn: int = limited(30, low=3, high=200, integer=True)
    seed: int = limited(0, low=0, high=2**31 - 1, integer=True)
    normals: str = limited('image', choices=NORMAL_METHODS)

    def __post_init__(self) -> None:
        check_limits(self)


@dataclass
class FrameResult:
    """
    Plane instances of one frame.

    Attributes
    ----------
    labels : (H, W) int32, 0 = unassigned or invalid depth, 1..M = plane instance.
    planes : (M, 4) float64, row ``i`` is the plane of label ``i + 1`` (camera frame).
    seconds : wall time of the segmentation (cloud, segmenter, back-projection of labels).
    stage_seconds : wall time per stage.
    pixel_index : (N,) int64 flat index ``v * W + u`` of every valid pixel, ascending; None
        when the result was built without it.
    xyz : (N, 3) float32 camera-frame point of each of those pixels (metres), so that the
        node, the quality metrics and grasp selection do not back-project the frame again.

    """

    labels: np.ndarray
    planes: np.ndarray
    seconds: float
    stage_seconds: dict[str, float] = field(default_factory=dict)
    pixel_index: np.ndarray | None = None
    xyz: np.ndarray | None = None

    def valid_points(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """``(pixel_index, xyz)`` of ``frame``'s valid pixels: this result's, or computed."""
        if self.pixel_index is not None and self.xyz is not None:
            return self.pixel_index, self.xyz
        return valid_points(frame.depth_m, frame.K)

    def labelled_points(self, frame: Frame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(pixel_index (N,), xyz (N, 3), labels (N,))`` of ``frame``'s valid pixels."""
        pixels, xyz = self.valid_points(frame)
        return pixels, xyz, self.labels.reshape(-1)[pixels]


@dataclass(frozen=True)
class PreparedCloud:
    """The sampled cloud of a frame and the wall time it took to build it."""

    cloud: Cloud
    seconds: float


def prepare_cloud(frame: Frame, config: PipelineConfig = PipelineConfig()) -> PreparedCloud:
    """Sample the frame's valid pixels and estimate normals (the segmenters' input)."""
    start = time.perf_counter()
    cloud = rgbd_to_cloud(
        frame.rgb, frame.depth_m, frame.K, normals_knn=config.normals_knn,
        num_points=config.num_points, rng=np.random.default_rng(config.seed),
        normals=config.normals,
    )
    return PreparedCloud(cloud, time.perf_counter() - start)


def segment_frame(
    frame: Frame,
    segmenter: PlaneSegmenter,
    config: PipelineConfig = PipelineConfig(),
    prepared: PreparedCloud | None = None,
) -> FrameResult:
    """
    Segment one validated frame.

    Labels reach every valid pixel through its nearest sample (in the image where that sample lies
    on the pixel's surface, else in 3-D:
    :func:`~moransac_core.geometry.cloud.labels_to_image_grid`).

    ``prepared`` (from :func:`prepare_cloud` with the same config) lets several segmenters
    share one cloud; its build time still counts in each result's ``seconds``.
    """
    prepared = prepared if prepared is not None else prepare_cloud(frame, config)
    stages = {'cloud': prepared.seconds}
    start = time.perf_counter()
    segmentation = segmenter.segment(prepared.cloud)
    stages['segment'] = time.perf_counter() - start
    pixels, xyz = valid_points(frame.depth_m, frame.K)
    labels = labels_to_image_grid(frame.depth_m, frame.K, prepared.cloud.pixel_index,
                                  prepared.cloud.xyz, segmentation.labels,
                                  valid_points=(pixels, xyz))
    stages['labels'] = time.perf_counter() - start - stages['segment']
    return FrameResult(labels, segmentation.planes, sum(stages.values()), stages, pixels, xyz)
