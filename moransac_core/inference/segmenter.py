"""The result every plane segmenter returns, and the interface they share."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from moransac_core.geometry.cloud import Cloud

__all__ = ['PlaneSegmenter', 'Segmentation', 'relabel_compact']


@dataclass
class Segmentation:
    """
    Plane instances on a cloud.

    Attributes
    ----------
    labels : (N,) int32, 0 = unassigned, 1..M = plane instance.
    planes : (M, 4) float64, row ``i`` is ``(nx, ny, nz, d)`` of label ``i + 1`` with a unit
        normal facing the camera and ``n . x + d = 0`` (camera optical frame, metres).

    """

    labels: np.ndarray
    planes: np.ndarray

    @property
    def num_planes(self) -> int:
        return int(self.planes.shape[0])


class PlaneSegmenter(Protocol):
    """A multi-plane segmenter: ``segment(cloud)`` is deterministic for a fixed config."""

    name: str

    def segment(self, cloud: Cloud) -> Segmentation:
        """Return plane instances of ``cloud``."""
        ...


def relabel_compact(labels: np.ndarray, planes: np.ndarray) -> Segmentation:
    """Renumber the non-empty labels to 1..M in increasing order of their old value; 0 stays 0."""
    labels = np.asarray(labels, np.int64)
    used = np.unique(labels[labels > 0])
    lookup = np.zeros(int(labels.max(initial=0)) + 1, np.int32)
    lookup[used] = np.arange(1, len(used) + 1, dtype=np.int32)
    planes = np.asarray(planes, np.float64).reshape(-1, 4)
    return Segmentation(lookup[labels].astype(np.int32), planes[used - 1] if len(used) else
                        np.zeros((0, 4)))
