"""
Pickers: a frame in, a suction point and normal (camera frame) out, or nothing with a reason.

* :class:`LabelPicker`: a label source and a selection rule. Sources:
  :func:`segmentation_labels` (a segmentation method through ``segment_frame``) and
  :func:`ground_truth_source` (perfect segments: the frame's ground-truth labels on valid
  depth). Rules: :func:`strategy_rule` (the grasp package's ``select_grasp_in_frame`` with a
  strategy) and :func:`centroid_rule` (the paper's bare rule, for tests).
* :class:`NormalStdPicker`: SuctionNet-1Billion's normal-STD baseline (``normal_std.py``).

A picker is called as ``picker(frame, key)``; ``key`` (hashable) names the scene state and
render seed, so a picker may cache work for frames it has seen (the label image of one method
is shared by both strategies while their rounds have not diverged).
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from moransac_core.io.frames import Frame

if TYPE_CHECKING:
    from moransac_core.grasp_bench.normal_std import NormalStdConfig
    from moransac_core.inference.frame import PipelineConfig
    from moransac_core.inference.segmenter import PlaneSegmenter

__all__ = [
    'CachedLabels', 'LabelPicker', 'NormalStdPicker', 'Pick', 'PickResult', 'Picker', 'Rule',
    'centroid_rule', 'ground_truth_labels', 'ground_truth_source', 'segmentation_labels',
    'strategy_rule',
]


@dataclass(frozen=True)
class Pick:
    """
    A suction target in the camera frame.

    Attributes
    ----------
    point : (3,) metres.
    normal : (3,) unit surface normal towards the camera; the approach is ``-normal``.
    cluster : the label picked (0 when the picker has no labels).
    score : the picker's score of the target.

    """

    point: np.ndarray
    normal: np.ndarray
    cluster: int = 0
    score: float = math.nan


@dataclass(frozen=True)
class PickResult:
    """A picker's answer: ``pick`` or None with ``reason``, and the seconds it took."""

    pick: Pick | None
    reason: str = ''
    seconds: float = 0.0


Picker = Callable[[Frame, Hashable], PickResult]
"""``picker(frame, key) -> PickResult``."""

Rule = Callable[[Frame, np.ndarray], PickResult]
"""``rule(frame, labels_image) -> PickResult``: a target from per-pixel labels."""


class _LruCache:
    def __init__(self, size: int) -> None:
        self.size = size
        self._items: OrderedDict[Hashable, object] = OrderedDict()

    def get(self, key: Hashable) -> object | None:
        if key in self._items:
            self._items.move_to_end(key)
            return self._items[key]
        return None

    def put(self, key: Hashable, value: object) -> None:
        self._items[key] = value
        self._items.move_to_end(key)
        while len(self._items) > self.size:
            self._items.popitem(last=False)


def strategy_rule(strategy: str, cup_radius_m: float = 0.015) -> Rule:
    """Return the grasp package's ``select_grasp_in_frame`` as a rule.

    With ``GraspConfig(strategy, cup)``.
    """
    from moransac_core.grasp import GraspConfig, select_grasp_in_frame

    config = GraspConfig(strategy=strategy, cup_radius_m=cup_radius_m)

    def rule(frame: Frame, labels: np.ndarray) -> PickResult:
        start = time.perf_counter()
        selection = select_grasp_in_frame(frame, labels, config)
        best = selection.best
        seconds = time.perf_counter() - start
        if best is None:
            return PickResult(None, selection.reason or 'no target', seconds)
        return PickResult(Pick(np.asarray(best.point, float), np.asarray(best.normal, float),
                               int(best.cluster), float(best.score)), '', seconds)

    return rule


def centroid_rule(frame: Frame, labels: np.ndarray, min_points: int = 200,
                  max_tilt_deg: float = 30.0, min_height_m: float = 0.01) -> PickResult:
    """
    Pick by the paper's bare rule, independent of the grasp package's selection.

    The table is the largest cluster; among the others with ``min_points``, tilted at most
    ``max_tilt_deg`` from it and ``min_height_m`` above it, the centroid highest above the table,
    along its normal. No planarity or size filter (a reference for tests and the ground-truth
    row).
    """
    from moransac_core.geometry.cloud import valid_points
    from moransac_core.geometry.clusters import summarize_clusters

    start = time.perf_counter()
    valid, xyz = valid_points(frame.depth_m, frame.K)
    clusters = summarize_clusters(xyz, np.asarray(labels).reshape(-1)[valid])
    big = np.flatnonzero(clusters.counts >= min_points)
    if len(big) < 2:
        return PickResult(None, 'fewer than two clusters', time.perf_counter() - start)
    table = big[np.argmax(clusters.counts[big])]
    normal = clusters.normals[table]
    others = big[big != table]
    heights = (clusters.centroids[others] - clusters.centroids[table]) @ normal
    tilt_ok = np.abs(clusters.normals[others] @ normal) >= math.cos(math.radians(max_tilt_deg))
    ok = tilt_ok & (heights >= min_height_m)
    if not ok.any():
        return PickResult(None, 'no cluster above the table', time.perf_counter() - start)
    best = others[ok][np.argmax(heights[ok])]
    pick = Pick(clusters.centroids[best].copy(), clusters.normals[best].copy(),
                int(clusters.labels[best]), float(heights[ok].max()))
    return PickResult(pick, '', time.perf_counter() - start)


def ground_truth_labels(frame: Frame) -> np.ndarray:
    """Return the frame's ground-truth segment labels on valid depth, 0 elsewhere (and at -1)."""
    if frame.labels is None:
        raise ValueError(f'{frame.name}: no ground-truth labels')
    depth = frame.depth_m
    labels = np.where(np.isfinite(depth) & (depth > 0), frame.labels, 0)
    return np.maximum(labels, 0).astype(np.int32)


class CachedLabels:
    """
    A label source, ``labels(frame)`` -> (H, W) int labels, remembering recent keys.

    One source per method, shared by the pickers of its strategies: while their rounds have
    not diverged they ask for the same keys and the method segments each frame once.
    """

    def __init__(self, labels: Callable[[Frame], np.ndarray], cache_size: int = 32) -> None:
        self._labels = labels
        self._cache = _LruCache(cache_size)

    def __call__(self, frame: Frame, key: Hashable) -> tuple[np.ndarray, float]:
        """Return the label image of ``frame`` and the seconds it took (0 when cached)."""
        cached = self._cache.get(key)
        if cached is not None:
            return cached, 0.0  # type: ignore[return-value]
        start = time.perf_counter()
        labels = self._labels(frame)
        self._cache.put(key, labels)
        return labels, time.perf_counter() - start


def segmentation_labels(segmenter: PlaneSegmenter, pipeline: PipelineConfig | None = None,
                        cache_size: int = 32) -> CachedLabels:
    """Return a segmentation method's per-pixel plane labels through ``segment_frame``."""
    from moransac_core.inference.frame import PipelineConfig, segment_frame

    config = pipeline if pipeline is not None else PipelineConfig()

    def labels(frame: Frame) -> np.ndarray:
        return segment_frame(frame, segmenter, config).labels

    return CachedLabels(labels, cache_size)


def ground_truth_source() -> CachedLabels:
    """Perfect segments: :func:`ground_truth_labels`."""
    return CachedLabels(ground_truth_labels, cache_size=4)


class LabelPicker:
    """``rule(frame, labels)`` with labels from a :class:`CachedLabels` source."""

    def __init__(self, source: CachedLabels, rule: Rule) -> None:
        self.source = source
        self.rule = rule

    def __call__(self, frame: Frame, key: Hashable) -> PickResult:
        labels, seconds = self.source(frame, key)
        result = self.rule(frame, labels)
        return PickResult(result.pick, result.reason, result.seconds + seconds)


class NormalStdPicker:
    """SuctionNet-1Billion's normal-STD baseline (see ``normal_std.py``)."""

    def __init__(self, config: NormalStdConfig | None = None) -> None:
        from moransac_core.grasp_bench.normal_std import NormalStdConfig

        self.config = config if config is not None else NormalStdConfig()

    def __call__(self, frame: Frame, key: Hashable) -> PickResult:
        from moransac_core.grasp_bench.normal_std import pick_normal_std

        pick, reason, seconds = pick_normal_std(frame, self.config)
        if pick is None:
            return PickResult(None, reason, seconds)
        return PickResult(Pick(pick.point, pick.normal, 0, pick.score), '', seconds)
