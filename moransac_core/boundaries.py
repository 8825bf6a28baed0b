"""
Boundary evidence between two groups of clusters before the merge joins them.

Algorithm 2 merges two groups when they are close and coplanar; it never asks whether the
surface between them is continuous, so the tops of two boxes of one height merge across the
gap between them, and rows of touching boxes become one cluster. :class:`BoundaryEvidence`
answers that question for the merge (``merge_clusters(..., veto=evidence.separated)``) with
two tests, each against the input clusters' own planes, never a refit that drifts:

* **Free space** (needs the full-resolution depth, ``Cloud.source``): the closest point
  pairs of the two groups are joined by a line in the image, and the valid pixels on it are
  back-projected. A pixel more than ``free_space_tau_m`` *behind* both clusters' planes
  (farther along its ray) is space seen through the surface: a gap between two objects. The
  groups are separated when every walked pair crosses at least ``free_space_min_pixels``
  such pixels. Pixels in front of the planes are occluders (an object lying across a table
  cut in pieces) and invalid pixels are unknown; neither counts.
* **Appearance** (touching objects of one height, whose gap is below a pixel): two groups of
  fewer than ``colour_max_points`` points each are separated when their median CIELAB
  colours differ by more than ``colour_delta_e`` (ΔE*ab). Large groups (tables) are exempt,
  so that shading across a table never splits it. **Off by default**: it helps the synthetic
  scenes, whose objects are one colour each, but cuts a printed box face of the real lab
  frames (the Cheez-It box of frame 0002) into a dozen clusters, one per patch of its
  artwork; a median colour cannot tell a print from an object boundary.

* **Appearance edge** (opt-in, ``edge``): the colour is compared where the groups meet, on
  the bands of points either side of their shared boundary, so that a print that runs across
  a cut between two sub-clusters of one face looks the same on both sides. Better than the
  median on the lab frames (the Cheez-It face keeps most of its area in one cluster), not yet
  clean enough to be the default: where the network's sub-clusters follow the print's own
  edges, a band test cuts there too.

Every test only ever vetoes a merge the geometric tests allowed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from moransac_core.config_checks import fail, is_int, is_number
from moransac_core.geometry.cloud import valid_depth_mask

__all__ = ['BoundaryConfig', 'BoundaryEvidence', 'rgb_to_lab']

_TREE_POINTS = 4096
"""A group's points in the kd-tree of the closest-pair search are sampled down to this."""

_QUERY_POINTS = 1024
"""The other group's points that query it are sampled down to this."""


@dataclass(frozen=True)
class BoundaryConfig:
    """
    The boundary tests of the merge (lengths in metres).

    Attributes
    ----------
    free_space : Veto a merge when the image line between the groups' closest points
        crosses free space (needs the frame's depth image).
    free_space_tau_m : A pixel is free space when it lies more than this behind both
        clusters' planes.
    free_space_min_pixels : Free-space pixels a line needs to count as crossing a gap.
    free_space_pairs : Closest point pairs walked; all must cross a gap for a veto.
    colour : Veto a merge of two small groups of different colour (off: it splits printed
        faces of real objects, see the module docstring).
    colour_delta_e : Median CIELAB colours further apart than this (ΔE*ab) differ.
    colour_max_points : The colour test applies when both groups have fewer points.
    edge : Veto a merge where the colour changes at the groups' shared boundary: the median
        CIELAB colours of the two bands either side (each group's points within
        ``edge_band_m`` of the other group) differ by more than ``colour_delta_e``.
    edge_band_m : Width of each band.
    edge_min_points : Both bands need this many points for the edge test to decide.

    """

    free_space: bool = True
    free_space_tau_m: float = 0.01
    free_space_min_pixels: int = 2
    free_space_pairs: int = 3
    colour: bool = False
    colour_delta_e: float = 8.0
    colour_max_points: int = 4000
    edge: bool = False
    edge_band_m: float = 0.01
    edge_min_points: int = 10

    def __post_init__(self) -> None:
        for name in ('free_space', 'colour', 'edge'):
            if not isinstance(getattr(self, name), bool):
                fail(self, name, 'a bool')
        for name in ('free_space_tau_m', 'colour_delta_e', 'edge_band_m'):
            if not (is_number(getattr(self, name)) and getattr(self, name) > 0):
                fail(self, name, 'a finite number > 0')
        for name in ('free_space_min_pixels', 'free_space_pairs', 'colour_max_points',
                     'edge_min_points'):
            if not (is_int(getattr(self, name)) and getattr(self, name) >= 1):
                fail(self, name, 'an int >= 1')

    @property
    def enabled(self) -> bool:
        """Whether any test is on."""
        return self.free_space or self.colour or self.edge


def rgb_to_lab(rgb: np.ndarray) -> np.ndarray:
    """CIELAB (D65) of sRGB colours ``rgb`` (..., 3) in [0, 1]; returns (..., 3) float64."""
    c = np.asarray(rgb, dtype=np.float64)
    linear = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    matrix = np.array([[0.4124564, 0.3575761, 0.1804375],
                       [0.2126729, 0.7151522, 0.0721750],
                       [0.0193339, 0.1191920, 0.9503041]])
    xyz = linear @ matrix.T / np.array([0.95047, 1.0, 1.08883])
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]),
                     200 * (f[..., 1] - f[..., 2])], axis=-1)


def _at_most(indices: np.ndarray, limit: int, rng: np.random.Generator) -> np.ndarray:
    """``indices``, or ``limit`` of them drawn from ``rng`` without replacement."""
    if len(indices) <= limit:
        return indices
    return indices[rng.choice(len(indices), limit, replace=False)]


class BoundaryEvidence:
    """
    The boundary tests on one cloud's clusters; :meth:`separated` is the merge's veto.

    Parameters
    ----------
    xyz : (N, 3) points of the cloud, metres, camera frame.
    rgb : (N, 3) their colours in [0, 1].
    pixel_index : (N,) flat pixel ``v * W + u`` of each point.
    labels : (N,) input cluster of each point in [0, K), -1 for none (the merge's labels).
    planes : (K, 4) the input clusters' planes, normals facing the camera.
    depth_m : (H, W) full-resolution depth (0 / non-finite = invalid), or None: no
        free-space test.
    K : (3, 3) intrinsics of ``depth_m``.
    config : The tests' parameters.

    """

    def __init__(self, xyz: np.ndarray, rgb: np.ndarray, pixel_index: np.ndarray,
                 labels: np.ndarray, planes: np.ndarray, depth_m: np.ndarray | None,
                 K: np.ndarray | None, config: BoundaryConfig | None = None) -> None:
        self.config = config if config is not None else BoundaryConfig()
        self.xyz = np.asarray(xyz, dtype=np.float64)
        self.planes = np.asarray(planes, dtype=np.float64)
        labels = np.asarray(labels, np.int64)
        self.labels = labels
        inside = labels >= 0
        order = np.flatnonzero(inside)[np.argsort(labels[inside], kind='stable')]
        bounds = np.concatenate([[0], np.cumsum(np.bincount(labels[inside],
                                                            minlength=len(planes)))])
        self.members = [order[bounds[k]:bounds[k + 1]] for k in range(len(planes))]
        # CIELAB only for the colour tests, which are off by default: not on every frame.
        self.lab = (rgb_to_lab(np.asarray(rgb)) if self.config.colour or self.config.edge
                    else None)
        self.depth = None
        if depth_m is not None and K is not None and self.config.free_space:
            depth = np.asarray(depth_m, dtype=np.float64)
            self.depth = np.where(valid_depth_mask(depth), depth, 0.0)
            self.K = np.asarray(K, dtype=np.float64)
            width = depth.shape[1]
            self.v, self.u = np.divmod(np.asarray(pixel_index, np.int64), width)

    def _points(self, clusters: np.ndarray) -> np.ndarray:
        # Sorted: the same groups give the same points, whatever order they merged in.
        return np.concatenate([self.members[int(k)] for k in np.sort(clusters)])

    def separated(self, clusters_a: np.ndarray, clusters_b: np.ndarray) -> bool:
        """
        Whether a boundary lies between the groups of input clusters ``clusters_a`` and
        ``clusters_b``: True vetoes their merge.
        """
        a, b = self._points(clusters_a), self._points(clusters_b)
        if len(a) == 0 or len(b) == 0:
            return False
        config = self.config
        if (config.colour and len(a) < config.colour_max_points
                and len(b) < config.colour_max_points):
            difference = np.median(self.lab[a], axis=0) - np.median(self.lab[b], axis=0)
            if float(np.linalg.norm(difference)) > config.colour_delta_e:
                return True
        if config.edge and self._edge(a, b):
            return True
        return self.depth is not None and self._free_space(a, b)

    def _edge(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the colour changes at the boundary: the bands either side differ."""
        config = self.config
        band_a = self._band(a, b)
        band_b = self._band(b, a)
        if min(len(band_a), len(band_b)) < config.edge_min_points:
            return False
        difference = np.median(self.lab[band_a], axis=0) - np.median(self.lab[band_b], axis=0)
        return float(np.linalg.norm(difference)) > config.colour_delta_e

    def _band(self, side: np.ndarray, other: np.ndarray) -> np.ndarray:
        """The points of ``side`` within ``edge_band_m`` of a point of ``other``."""
        tree_points = _at_most(other, _TREE_POINTS, np.random.default_rng(len(other)))
        distance, _ = cKDTree(self.xyz[tree_points]).query(
            self.xyz[side], k=1, distance_upper_bound=self.config.edge_band_m)
        return side[np.isfinite(distance)]

    def _free_space(self, a: np.ndarray, b: np.ndarray) -> bool:
        config = self.config
        small, large = (a, b) if len(a) <= len(b) else (b, a)
        rng = np.random.default_rng(len(small) * 7919 + len(large))
        large = _at_most(large, _TREE_POINTS, rng)
        small = _at_most(small, _QUERY_POINTS, rng)
        distance, nearest = cKDTree(self.xyz[large]).query(self.xyz[small], k=1)
        pairs = np.argsort(distance, kind='stable')[:config.free_space_pairs]
        return all(self._gap(int(small[i]), int(large[nearest[i]])) for i in pairs)

    def _gap(self, p: int, q: int) -> bool:
        """Whether the image line from point ``p`` to point ``q`` crosses free space."""
        config = self.config
        steps = int(max(abs(self.u[q] - self.u[p]), abs(self.v[q] - self.v[p])))
        if steps < 2:
            return False
        t = np.arange(1, steps) / steps
        u = np.rint(self.u[p] + t * (self.u[q] - self.u[p])).astype(np.int64)
        v = np.rint(self.v[p] + t * (self.v[q] - self.v[p])).astype(np.int64)
        z = self.depth[v, u]
        valid = z > 0
        if valid.sum() < config.free_space_min_pixels:
            return False
        z, u, v = z[valid], u[valid], v[valid]
        K = self.K
        points = np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], 1)
        behind = np.ones(len(z), bool)
        for point in (p, q):
            plane = self.planes[self.labels[point]]
            # Normals face the camera: the camera side is positive, behind is negative.
            behind &= points @ plane[:3] + plane[3] < -config.free_space_tau_m
        return int(behind.sum()) >= config.free_space_min_pixels
