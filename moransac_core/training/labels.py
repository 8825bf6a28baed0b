"""
Segment labels per pixel for the loss's ``teacher`` and ``ground_truth`` label sources.

A label image is (H, W) int32 with one segment per pixel, 0 or -1 meaning none (see
:mod:`.losses` for how the loss uses it). Training clouds take each point's segment from the
pixel it came from (``Cloud.pixel_index``), so one image serves every sample of a frame.

``teacher``
    The plane segments of the full MO-RANSAC post-process without a network: a
    ``MORansacSegmenter(MORansacConfig(variant='fps-postprocess'))`` on the frame's cloud as
    inference builds it (``prepare_cloud`` with the default
    :class:`~moransac_core.inference.frame.PipelineConfig`, so the boundary tests see the
    depth image),
    each valid pixel labelled by its nearest sampled point (``segment_frame``). Needs no
    labels, so it works on real frames. It costs about 0.7 s a frame, so each frame's image is
    computed once and cached as ``<cache>/<hash>.npz`` (the hash covers the frame's identity
    and :data:`TEACHER_VERSION`; the file also holds the frame's name); the computation is
    deterministic (seed 0).
``ground_truth``
    The frame's plane labels (``Frame.labels``: synthetic frames have one per object face,
    0 = non-planar, -1 = flying pixels); a frame without labels falls back to the teacher.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any, cast

import numpy as np

from moransac_core.io.frames import Frame
from moransac_core.training.config import LABEL_SOURCES

__all__ = ['TEACHER_VERSION', 'SegmentLabeller', 'point_segments', 'teacher_label_image']

TEACHER_VERSION = 1
"""Version of the teacher's labels; a cached image of another version is recomputed."""

_SEGMENTER: Any = None


def _teacher_segmenter() -> Any:
    """Return the network-free segmenter of the teacher, built once per process."""
    global _SEGMENTER
    if _SEGMENTER is None:
        from moransac_core.inference import MORansacConfig, MORansacSegmenter

        _SEGMENTER = MORansacSegmenter(MORansacConfig(variant='fps-postprocess'))
    return _SEGMENTER


def teacher_label_image(frame: Frame) -> np.ndarray:
    """
    Compute the teacher's (H, W) int32 plane segments of ``frame`` (0: none), not cached.

    ``fps-postprocess`` on ``prepare_cloud(frame)`` (32768 points, seed 0), labels brought to
    every valid pixel by its nearest sampled point.
    """
    from moransac_core.inference.frame import segment_frame

    return segment_frame(frame, _teacher_segmenter()).labels.astype(np.int32)


class SegmentLabeller:
    """
    Label images of frames for one label source (picklable, for loader workers).

    ``source`` is ``'teacher'`` or ``'ground_truth'``; ``cache_dir`` holds the teacher's images
    (None: computed every time). :attr:`computed` counts the teacher runs of this process.
    """

    def __init__(self, source: str, cache_dir: str | Path | None = None) -> None:
        if source not in LABEL_SOURCES or source == 'ransac':
            raise ValueError(f"source must be 'teacher' or 'ground_truth', got {source!r}")
        self.source = source
        self.cache_dir = None if cache_dir is None else Path(cache_dir)
        self.computed = 0

    def cache_path(self, key: str) -> Path | None:
        """Return the cache file of the frame identified by ``key`` (None without a cache)."""
        if self.cache_dir is None:
            return None
        digest = hashlib.sha1(f'{TEACHER_VERSION}|{key}'.encode()).hexdigest()[:20]
        return self.cache_dir / f'{digest}.npz'

    def __call__(self, frame: Frame, key: str, name: str = '') -> np.ndarray:
        """
        Return the (H, W) int32 label image of ``frame`` (<= 0: no segment).

        ``key`` identifies the frame for the cache (a file path, or a synthetic frame's name
        and generator settings); ``name`` is stored in the cache file, for people reading it.
        """
        if self.source == 'ground_truth' and frame.labels is not None:
            return np.asarray(frame.labels, np.int32)
        path = self.cache_path(key)
        if path is not None and path.is_file():
            try:
                with np.load(path) as stored:
                    labels = stored['labels']
                    if (int(stored['version']) == TEACHER_VERSION
                            and labels.shape == frame.shape):
                        return cast('np.ndarray', labels.astype(np.int32))
            except (OSError, ValueError, KeyError):
                pass  # unreadable (e.g. a half-written file of a killed run): recompute
        labels = teacher_label_image(frame)
        self.computed += 1
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            temporary = path.with_name(f'{path.stem}.{os.getpid()}.tmp.npz')
            np.savez_compressed(temporary, labels=labels, version=TEACHER_VERSION,
                                name=name or key)
            os.replace(temporary, path)
        return labels


def point_segments(labels: np.ndarray, pixel_index: np.ndarray) -> np.ndarray:
    """Segments (n,) int64 of cloud points from a label image and their flat pixel indices."""
    return np.asarray(labels).reshape(-1)[np.asarray(pixel_index, np.int64)].astype(np.int64)
