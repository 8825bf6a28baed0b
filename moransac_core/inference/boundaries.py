"""
Boundary evidence between two groups of clusters before the merge joins them.

Algorithm 2 merges two groups when they are close and coplanar; it never asks whether the
surface between them is continuous, so the tops of two boxes of one height merge across the
gap between them, and rows of touching boxes become one cluster. :class:`BoundaryEvidence`
answers that question for the merge (``merge_clusters(..., veto=evidence.separated)``). Every
test looks at where the two groups meet (their *boundary pairs*: points of the smaller group
within ``boundary_band_m`` of the groups' closest distance, each with its nearest point of the
other group) and measures against the input clusters' own planes there, never against a
merged group's refit, which drifts as a group grows:

* **Seam split** (:func:`split_at_seams`, before the merge): a sub-plane cluster that lies on
  the tops of two touching boxes of one height passes RANSAC as one plane and never meets
  the merge's tests; it is cut into the pieces that no seam of the depth image separates.
* **Free space along the seam** (needs the full-resolution depth, ``Cloud.source``): the
  image line of each boundary pair is walked on the depth image. A valid pixel more than τ
  *behind* both clusters' planes (farther along its ray) is space seen through the surface:
  a gap between two objects; τ is ``free_space_tau_m`` or ``free_space_sigmas`` σ, whichever
  is larger, σ the clusters' own noise (:func:`cluster_noise`). A *thin hole*
  (:class:`DepthSeams`: a short run of invalid pixels amid valid depth, which is what a depth
  camera leaves of a narrow gap) counts too, on a line that crosses no occluder. The groups
  are separated when at least ``free_space_fraction`` of the walked lines cross such a
  pixel. One pixel is enough: a seam of 1-2 mm between two boxes is one pixel wide at 0.7 m,
  and a ray that falls into it sees the boxes' sides or the table, a depth no noise produces
  on a continuous surface. Pixels in front of the planes are occluders (an object lying
  across a table cut in pieces); there, and in wide runs of holes (a stereo shadow), thin
  holes are an object's edge, not a seam.
* **Step at the seam**: the points of the smaller group along the boundary are measured
  against the planes of the other group's clusters they face. Where those planes are
  parallel to the points' own (median angle under ``step_parallel_deg``), a share of
  ``free_space_fraction`` of them off those planes by more than ``max(step_min_m,
  step_sigmas σ(z))`` is a step: a tray or a thin book lying
  on the table, a box a few millimetres taller than its neighbour, all within δ of one plane
  for Algorithm 2. Only boundary pairs closer than ``adjacency_m`` count (a plane is not
  extrapolated across a gap). No angle vetoes on its own: on validation frames the facing
  planes of two clusters of one true surface differ by 44° or more at the 90th percentile
  (cans, bowls, bags).
* **Adjacency**: Algorithm 2's β (0.2 m) lets table pieces that clutter cuts apart join
  again. It is kept for support surfaces only: unless one of the two groups spans
  ``support_extent_m`` or more (its bounding-box diagonal), groups whose closest points are
  more than ``adjacency_m`` apart stay apart (two box tops of one height with a taller
  object between them, which free space cannot see past).
* **A faint seam and a colour edge**: where the seam is seen on some lines
  (``colour_seam_fraction``, 10 %) but fewer than free space asks for, the colours of the
  bands either side of the boundary decide (the ``edge`` test below): touching boxes of one
  height whose gap is narrower than a pixel on most rows. A print on one face changes colour
  without any seam, so it never vetoes there.
* **Appearance** (opt-in, touching objects of one height whose gap is below a pixel): two
  groups of fewer than ``colour_max_points`` points each are separated when their median
  CIELAB colours differ by more than ``colour_delta_e`` (ΔE*ab). Large groups (tables) are
  exempt, so that shading across a table never splits it. **Off by default**: it helps the
  synthetic scenes, whose objects are mostly one colour each, but cuts a printed box face of
  the real lab frames (the Cheez-It box of frame 0002) into a dozen clusters, one per patch of
  its artwork; a median colour cannot tell a print from an object boundary.
* **Appearance edge** (opt-in, ``edge``): the colour is compared where the groups meet, on
  the bands of points either side of their shared boundary, so that a print that runs across
  a cut between two sub-clusters of one face looks the same on both sides. Better than the
  median on the lab frames (the Cheez-It face keeps most of its area in one cluster), not yet
  clean enough to be the default: where the network's sub-clusters follow the print's own
  edges, a band test cuts there too.

Every test only ever vetoes a merge the geometric tests allowed; each depends only on the two
sets of input clusters, so the fast and the literal merge still give one partition.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, cast

import numpy as np
from scipy.spatial import cKDTree

from moransac_core.config_checks import fail, is_int, is_number
from moransac_core.geometry.cloud import valid_depth_mask
from moransac_core.geometry.noise import DepthNoise
from moransac_core.geometry.planes import fit_planes_by_label
from moransac_core.geometry.ransac import is_valid_plane
from moransac_core.jit import kernel

__all__ = ['BoundaryConfig', 'BoundaryEvidence', 'DepthSeams', 'SeamSplit', 'cluster_noise',
           'group_medians', 'group_medians_reference', 'rgb_to_lab', 'split_at_seams']

_TREE_POINTS = 4096
"""A group's points in the kd-tree of the closest-pair search are sampled down to this."""

_QUERY_POINTS = 1024
"""The other group's points that query it are sampled down to this."""

_COMPILED_PAIR_LIMIT = 1 << 19
"""Up to this many (point, window point) pairs the compiled search of the closest pairs
compares them all; above, a kd-tree does."""

_PAIR_WINDOW_M = 0.03
"""The closest-pair search looks first at the points of the larger group this close to the
smaller group's bounding box (exact whenever the closest distance plus the band fits in it)."""

_HOLE_WINDOW_PX = 11
_HOLE_DENSITY_MAX = 0.25
"""A thin hole is a seam only where fewer than this share of the pixels of the
``_HOLE_WINDOW_PX`` square around it are holes (a seam of 1-2 pixels fills 9-18 %)."""

_MIN_STEP_PAIRS = 3
"""The step test decides only on at least this many close boundary pairs."""


@dataclass(frozen=True)
class BoundaryConfig:
    """
    The boundary tests of the merge (lengths in metres; see the module docstring).

    Attributes
    ----------
    boundary_band_m : The boundary pairs are the smaller group's points closer to the other
        group than the groups' closest distance plus this.
    seam_split : Before the merge, cut each input cluster where a seam of the depth image
        crosses it (:func:`split_at_seams`; needs the frame's depth image).
    free_space : Veto a merge when the image lines of the boundary pairs cross free space
        (needs the frame's depth image).
    free_space_tau_m : A pixel is free space when it lies more than this (or
        ``free_space_sigmas`` σ, if larger) behind both clusters' planes; σ is the larger
        of the two clusters' noise (:func:`cluster_noise`).
    free_space_sigmas : See ``free_space_tau_m``.
    free_space_min_pixels : Free-space pixels a line needs to count as crossing a gap.
    free_space_pairs : Boundary pairs whose lines are walked (at most).
    free_space_fraction : The share of walked lines that must cross a gap for a veto.
    seam_hole_px : An invalid pixel in a run of at most this many along its row or column is
        a seam too (depth cameras lose most pixels of a narrow gap); 0: holes never count.
        Wider runs are unknown (the stereo shadow beside an object on a table).
    step : Veto a merge across a step at the boundary.
    step_min_m : Where at least ``free_space_fraction`` of the close boundary pairs lie more
        than this (or ``step_sigmas`` σ(z), if larger) off the facing planes, there is a step.
    step_sigmas : See ``step_min_m``.
    split_jump_sigmas : The seam split also cuts a link whose ends differ in height above
        their cluster's plane by more than this many times the noise of a difference,
        ``√2 σ(z)`` of the camera. A few links of a smooth surface are cut too (1 % at 2.5),
        far too few to cut it apart; the links up a step are nearly all cut.
    step_parallel_deg : The step test decides only where the facing planes are parallel
        within this median angle (curved surfaces and creases are left to Algorithm 2).
    adjacency : Veto a merge of two groups farther apart than ``adjacency_m`` unless one is a
        support surface.
    adjacency_m : Groups whose closest points are nearer are adjacent; the step test uses
        only boundary pairs nearer than this.
    support_extent_m : A group whose bounding-box diagonal is at least this is a support
        surface, which merges over Algorithm 2's β.
    noise : The depth camera's σ(z) (:class:`~moransac_core.geometry.noise.DepthNoise`),
        the least noise a cluster is taken to have at its depth.
    colour_seam : Veto a merge where a faint seam (at least ``colour_seam_fraction`` of the
        walked lines cross a gap, fewer than ``free_space_fraction``) and a change of colour
        at the boundary (the ``edge`` test) meet: touching objects whose gap is below a
        pixel on most lines. A print inside one face changes colour with no seam.
    colour_seam_fraction : See ``colour_seam``.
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

    boundary_band_m: float = 0.01
    seam_split: bool = True
    free_space: bool = True
    free_space_tau_m: float = 0.004
    free_space_sigmas: float = 4.0
    free_space_min_pixels: int = 1
    free_space_pairs: int = 16
    free_space_fraction: float = 0.3
    seam_hole_px: int = 3
    step: bool = True
    step_min_m: float = 0.004
    step_sigmas: float = 1.5
    step_parallel_deg: float = 8.0
    split_jump_sigmas: float = 2.5
    adjacency: bool = True
    adjacency_m: float = 0.03
    support_extent_m: float = 0.25
    noise: DepthNoise = field(default_factory=DepthNoise)
    colour_seam: bool = True
    colour_seam_fraction: float = 0.1
    colour: bool = False
    colour_delta_e: float = 8.0
    colour_max_points: int = 4000
    edge: bool = False
    edge_band_m: float = 0.01
    edge_min_points: int = 10

    def __post_init__(self) -> None:
        for name in ('seam_split', 'free_space', 'step', 'adjacency', 'colour_seam', 'colour',
                     'edge'):
            if not isinstance(getattr(self, name), bool):
                fail(self, name, 'a bool')
        for name in ('boundary_band_m', 'free_space_tau_m', 'free_space_sigmas', 'step_min_m',
                     'step_sigmas', 'step_parallel_deg', 'split_jump_sigmas', 'adjacency_m',
                     'support_extent_m', 'colour_delta_e', 'edge_band_m'):
            if not (is_number(getattr(self, name)) and getattr(self, name) > 0):
                fail(self, name, 'a finite number > 0')
        if not (is_number(self.free_space_fraction) and 0 < self.free_space_fraction <= 1):
            fail(self, 'free_space_fraction', 'in (0, 1]')
        if not (is_number(self.colour_seam_fraction)
                and 0 < self.colour_seam_fraction <= self.free_space_fraction):
            fail(self, 'colour_seam_fraction', 'in (0, free_space_fraction]')
        if not (is_int(self.seam_hole_px) and self.seam_hole_px >= 0):
            fail(self, 'seam_hole_px', 'an int >= 0')
        for name in ('free_space_min_pixels', 'free_space_pairs', 'colour_max_points',
                     'edge_min_points'):
            if not (is_int(getattr(self, name)) and getattr(self, name) >= 1):
                fail(self, name, 'an int >= 1')
        if not isinstance(self.noise, DepthNoise):
            fail(self, 'noise', 'a DepthNoise')

    @property
    def enabled(self) -> bool:
        """Whether any test is on."""
        return self.free_space or self.step or self.adjacency or self.colour or self.edge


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
    """Return ``indices``, or ``limit`` of them drawn from ``rng`` without replacement."""
    if len(indices) <= limit:
        return indices
    return indices[rng.choice(len(indices), limit, replace=False)]


def cluster_noise(xyz: np.ndarray, labels: np.ndarray, planes: np.ndarray,
                  noise: DepthNoise | None = None) -> np.ndarray:
    """
    Measure the depth noise σ (K,) of each cluster, metres, never below the camera's σ(z).

    The robust spread (1.4826 x the median absolute residual) of the cluster's points about
    its plane, or ``noise.sigma_m`` at the cluster's median depth if that is larger; clusters
    without points get the floor. Measured, because the noise also grows with the incidence
    angle and differs from camera to camera, and the thresholds that use it (free space,
    step) must hold on every surface of the frame.
    """
    noise = noise if noise is not None else DepthNoise()
    xyz = np.asarray(xyz, dtype=np.float64)
    labels = np.asarray(labels, np.int64)
    planes = np.asarray(planes, dtype=np.float64)
    count = len(planes)
    sigma = np.full(count, noise.floor_m)
    inside = np.flatnonzero(labels >= 0)
    if not len(inside) or not count:
        return sigma
    own = labels[inside]
    residual = np.abs(np.einsum('ni,ni->n', xyz[inside], planes[own, :3]) + planes[own, 3])
    present = np.unique(own)
    spread = 1.4826 * group_medians(own, residual, count)[present]
    floor = noise.sigma_m(group_medians(own, xyz[inside, 2], count)[present])
    sigma[present] = np.where(np.isfinite(spread), np.maximum(spread, floor), floor)
    return sigma


def group_medians(groups: np.ndarray, values: np.ndarray, count: int) -> np.ndarray:
    """
    Compute the median of ``values`` (n,) in each group of ``groups`` (n,) in [0, count).

    The median is as ``np.median`` gives it (the mean of the two middle values of an even group);
    NaN for a group without values. Compiled (a bucket per group, each sorted on its own) or,
    without numba, :func:`group_medians_reference`.
    """
    groups = np.asarray(groups, np.int64)
    values = np.asarray(values, dtype=np.float64)
    medians = kernel(_build_group_medians)
    if medians is None or not len(values):
        return group_medians_reference(groups, values, count)
    return cast('np.ndarray', medians(groups, values, int(count)))


def group_medians_reference(groups: np.ndarray, values: np.ndarray, count: int) -> np.ndarray:
    """:func:`group_medians` in numpy: one sort of all values by (group, value)."""
    groups = np.asarray(groups, np.int64)
    values = np.asarray(values, dtype=np.float64)
    out = np.full(count, np.nan)
    if not len(values):
        return out
    order = np.lexsort((values, groups))
    ordered = values[order]
    sizes = np.bincount(groups, minlength=count)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    present = np.flatnonzero(sizes)
    low = starts[present] + (sizes[present] - 1) // 2
    high = starts[present] + sizes[present] // 2
    out[present] = 0.5 * (ordered[low] + ordered[high])
    return out


def _build_group_medians(numba: Any) -> Callable[..., np.ndarray]:
    @numba.njit(cache=True)  # type: ignore[untyped-decorator]
    def group_medians(groups: np.ndarray, values: np.ndarray,
                      count: int) -> np.ndarray:  # pragma: no cover - compiled
        sizes = np.zeros(count + 1, np.int64)
        for g in groups:
            sizes[g + 1] += 1
        starts = np.cumsum(sizes)
        fill = starts[:-1].copy()
        bucket = np.empty(len(values))
        for i in range(len(values)):
            bucket[fill[groups[i]]] = values[i]
            fill[groups[i]] += 1
        out = np.full(count, np.nan)
        for g in range(count):
            size = starts[g + 1] - starts[g]
            if size == 0:
                continue
            part = np.sort(bucket[starts[g]:starts[g + 1]])
            out[g] = 0.5 * (part[(size - 1) // 2] + part[size // 2])
        return out

    return cast('Callable[..., np.ndarray]', group_medians)


def _shifted(image: np.ndarray, offset: int, axis: int) -> np.ndarray:
    """``image`` moved ``offset`` pixels along ``axis`` (out[i] = image[i - offset]), 0 filled."""
    out = np.zeros_like(image)
    source = [slice(None)] * 2
    target = [slice(None)] * 2
    if offset > 0:
        source[axis], target[axis] = slice(None, -offset), slice(offset, None)
    else:
        source[axis], target[axis] = slice(-offset, None), slice(None, offset)
    out[tuple(target)] = image[tuple(source)]
    return out


class DepthSeams:
    """
    One depth image prepared for the seam tests.

    Attributes
    ----------
    depth : (H, W) float64 depth, 0 where invalid.
    K : (3, 3) intrinsics.
    thin_hole : (H, W) bool, invalid pixels in a run of at most ``seam_hole_px`` along their
        row or their column, amid mostly valid depth: the holes a depth camera leaves in a
        narrow gap between two objects. Wider runs (a stereo shadow) and holes among many
        others (grazing incidence, a dark surface) are unknown.

    """

    def __init__(self, depth_m: np.ndarray, K: np.ndarray,
                 config: BoundaryConfig | None = None) -> None:
        from scipy.ndimage import uniform_filter

        config = config if config is not None else BoundaryConfig()
        depth = np.asarray(depth_m, dtype=np.float64)
        if depth.ndim != 2:
            raise ValueError(f'depth_m must be (H, W), got shape {depth.shape}')
        self.depth = np.where(valid_depth_mask(depth), depth, 0.0)
        self.K = np.asarray(K, dtype=np.float64)
        hole = self.depth <= 0
        longest = config.seam_hole_px
        thin = np.zeros(hole.shape, bool)
        if longest:
            for axis in (0, 1):
                # Steps to the nearest valid pixel backwards and forwards, capped past longest.
                back = np.full(hole.shape, longest + 1)
                ahead = np.full(hole.shape, longest + 1)
                for step in range(longest, 0, -1):
                    back[_shifted(~hole, step, axis)] = step
                    ahead[_shifted(~hole, -step, axis)] = step
                thin |= back + ahead - 1 <= longest
        # Where holes are everywhere (grazing incidence, a dark or shiny surface) a thin run
        # is no seam: only holes amid valid depth count.
        density = uniform_filter(hole.astype(np.float32), _HOLE_WINDOW_PX, mode='nearest')
        self.thin_hole = thin & hole & (density < _HOLE_DENSITY_MAX)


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
                 K: np.ndarray | None, config: BoundaryConfig | None = None,
                 seams: DepthSeams | None = None) -> None:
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
        self._rgb = rgb
        self.depth = None
        if depth_m is not None and K is not None and self.config.free_space:
            if seams is None:
                seams = DepthSeams(depth_m, K, self.config)
            self.depth, self.K, self.thin_hole = seams.depth, seams.K, seams.thin_hole
            self.v, self.u = np.divmod(np.asarray(pixel_index, np.int64), self.depth.shape[1])
            self.sigma = cluster_noise(self.xyz, labels, self.planes, self.config.noise)

    @cached_property
    def lab(self) -> np.ndarray:
        """CIELAB of the points, on the first colour test that needs it (most frames none)."""
        return rgb_to_lab(np.asarray(self._rgb))

    def _points(self, clusters: np.ndarray) -> np.ndarray:
        # Sorted: the same groups give the same points, whatever order they merged in.
        return np.concatenate([self.members[int(k)] for k in np.sort(clusters)])

    def separated(self, clusters_a: np.ndarray, clusters_b: np.ndarray) -> bool:
        """
        Tell whether a boundary lies between two groups of input clusters.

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
        if not ((config.free_space and self.depth is not None) or config.step
                or config.adjacency):
            return False
        pairs = self._boundary_pairs(a, b)
        if config.adjacency and self._apart(a, b, pairs):
            return True
        if config.step and self._step(pairs):
            return True
        if not (config.free_space and self.depth is not None):
            return False
        share = self._seam_share(pairs)
        if share >= config.free_space_fraction:
            return True
        # A faint seam (a gap narrower than a pixel, seen on a few lines) and a change of
        # colour across it: two touching objects. A print on one face has no seam at all.
        return config.colour_seam and share >= config.colour_seam_fraction and self._edge(a, b)

    def _boundary_pairs(self, a: np.ndarray, b: np.ndarray) -> _Pairs:
        """Points of the smaller group where the groups meet, each with its nearest other."""
        config = self.config
        small, large = (a, b) if len(a) <= len(b) else (b, a)
        if len(large) > _TREE_POINTS or len(small) > _QUERY_POINTS:
            rng = np.random.default_rng(len(small) * 7919 + len(large))
            large = _at_most(large, _TREE_POINTS, rng)
            small = _at_most(small, _QUERY_POINTS, rng)
        found = self._pairs_near(small, large)
        if found is not None:
            return found
        distance, nearest = cKDTree(self.xyz[large]).query(self.xyz[small], k=1)
        closest = float(distance.min())
        near = np.flatnonzero(distance <= closest + config.boundary_band_m)
        return _Pairs(small[near], large[nearest[near]], distance[near], closest)

    def _pairs_near(self, small: np.ndarray, large: np.ndarray) -> _Pairs | None:
        """
        :meth:`_boundary_pairs` from the points of ``large`` near ``small`` only, or None.

        The nearest point of ``large`` to a point of ``small`` at distance d lies inside the
        bounding box of ``small`` grown by d. So with the box grown by a window w, every pair
        with d <= w is found exactly, the closest one among them; when the closest distance
        plus the band is at most w, that is every pair the full search keeps. Most vetoed
        groups touch, and the window holds a few hundred of a table's thousands of points.
        """
        window = _PAIR_WINDOW_M
        band = self.config.boundary_band_m
        compiled = kernel(_build_nearest_in_window)
        status = 2  # 0: nothing in the window, 1: searched, 2: for the kd-tree
        if compiled is not None:
            status, distance, nearest = compiled(self.xyz, np.asarray(small, np.int64),
                                                 np.asarray(large, np.int64), window,
                                                 _COMPILED_PAIR_LIMIT)
            if status == 0:
                return None
            inside = np.arange(len(large))
        if status == 2:
            points = self.xyz[small]
            low, high = points.min(axis=0) - window, points.max(axis=0) + window
            others = self.xyz[large]
            inside = np.flatnonzero(((others >= low) & (others <= high)).all(axis=1))
            if not len(inside):
                return None
            distance, nearest = cKDTree(others[inside]).query(points, k=1,
                                                              distance_upper_bound=window)
        closest = float(distance.min())
        if not closest + band <= window:  # also when nothing lies within the window
            return None
        near = np.flatnonzero(distance <= closest + band)
        return _Pairs(small[near], large[inside[nearest[near]]], distance[near], closest)

    def _apart(self, a: np.ndarray, b: np.ndarray, pairs: _Pairs) -> bool:
        """Whether two groups that are no support surface are farther apart than adjacent."""
        config = self.config
        if pairs.closest <= config.adjacency_m:
            return False
        return all(float(np.linalg.norm(np.ptp(self.xyz[g], axis=0))) < config.support_extent_m
                   for g in (a, b))

    def _step(self, pairs: _Pairs) -> bool:
        """Whether the boundary points lie off the facing planes, which are parallel: a step."""
        config = self.config
        close = pairs.distance <= config.adjacency_m
        if np.count_nonzero(close) < _MIN_STEP_PAIRS:
            return False
        points, facing = pairs.own[close], pairs.other[close]
        own_planes = self.planes[self.labels[points]]
        other_planes = self.planes[self.labels[facing]]
        cosine = float(np.median(np.abs(np.einsum('ni,ni->n', own_planes[:, :3],
                                                  other_planes[:, :3]))))
        if np.degrees(np.arccos(min(cosine, 1.0))) >= config.step_parallel_deg:
            return False
        xyz = self.xyz[points]
        offset = np.abs(np.einsum('ni,ni->n', xyz, other_planes[:, :3]) + other_planes[:, 3])
        # The camera's σ(z), not the clusters' measured spread: a cluster still straddling
        # the step has the step in its spread.
        limit = np.maximum(config.step_min_m, config.step_sigmas * config.noise.sigma_m(xyz[:, 2]))
        # A share, not a median: a small piece that already bridges the step (a fragment
        # of the tray merged into the table) holds only a few of the pairs.
        return float(np.mean(offset > limit)) >= config.free_space_fraction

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
        """Return the points of ``side`` within ``edge_band_m`` of a point of ``other``."""
        tree_points = _at_most(other, _TREE_POINTS, np.random.default_rng(len(other)))
        distance, _ = cKDTree(self.xyz[tree_points]).query(
            self.xyz[side], k=1, distance_upper_bound=self.config.edge_band_m)
        return cast('np.ndarray', side[np.isfinite(distance)])

    def _seam_share(self, pairs: _Pairs) -> float:
        """
        Return the share of the walked boundary lines that cross a gap (:meth:`_gaps`).

        At most ``free_space_pairs`` lines are walked, spread along the boundary.
        """
        config = self.config
        count = len(pairs.own)
        walked = np.arange(count)
        if count > config.free_space_pairs:  # spread along the boundary, deterministically
            walked = np.linspace(0, count - 1, config.free_space_pairs).round().astype(int)
        if not len(walked):
            return 0.0
        return float(np.count_nonzero(self._gaps(pairs.own[walked], pairs.other[walked]))
                     / len(walked))

    def _gaps(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """
        Apply :meth:`_gap` to every pair ``(p[i], q[i])`` at once (m,) bool.

        The lines are padded to the longest, each pixel's tests masked to its own line.
        """
        config = self.config
        du, dv = self.u[q] - self.u[p], self.v[q] - self.v[p]
        steps = np.maximum(np.abs(du), np.abs(dv))
        out = np.zeros(len(p), bool)
        walk = np.flatnonzero(steps >= 2)
        if not len(walk):
            return out
        steps, du, dv = steps[walk], du[walk], dv[walk]
        longest = int(steps.max())
        # Pixel i of line j at t = i / steps[j], i = 1 .. steps[j] - 1 (the ends excluded).
        i = np.arange(1, longest)
        on_line = i[None, :] < steps[:, None]
        t = np.minimum(i[None, :], steps[:, None]) / steps[:, None]
        u = np.rint(self.u[p[walk], None] + t * du[:, None]).astype(np.int64)
        v = np.rint(self.v[p[walk], None] + t * dv[:, None]).astype(np.int64)
        z = cast('np.ndarray', self.depth)[v, u]
        valid = (z > 0) & on_line
        thin_hole = (self.thin_hole[v, u] & on_line).any(axis=1)
        K = self.K
        ray_x, ray_y = (u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]
        clusters = np.stack([self.labels[p[walk]], self.labels[q[walk]]], axis=1)
        tau = np.maximum(config.free_space_tau_m,
                         config.free_space_sigmas * self.sigma[clusters].max(axis=1))[:, None]
        behind = valid.copy()
        in_front = valid.copy()
        for side in range(2):
            n = self.planes[clusters[:, side]]
            height = z * (n[:, 0, None] * ray_x + n[:, 1, None] * ray_y + n[:, 2, None]) \
                + n[:, 3, None]
            behind &= height < -tau
            in_front &= height > tau
        enough = valid.sum(axis=1) >= config.free_space_min_pixels
        gap = behind.sum(axis=1) >= config.free_space_min_pixels
        gap |= thin_hole & ~in_front.any(axis=1)
        out[walk] = gap & (enough | thin_hole)
        return out

    def _gap(self, p: int, q: int) -> bool:
        """
        Tell whether the image line from point ``p`` to point ``q`` crosses a gap.

        A gap is a pixel behind both clusters' planes, or a thin hole on a line that crosses
        no occluder.

        One line at a time, the reference of :meth:`_gaps` (the tests hold them equal).
        """
        config = self.config
        steps = int(max(abs(self.u[q] - self.u[p]), abs(self.v[q] - self.v[p])))
        if steps < 2:
            return False
        t = np.arange(1, steps) / steps
        u = np.rint(self.u[p] + t * (self.u[q] - self.u[p])).astype(np.int64)
        v = np.rint(self.v[p] + t * (self.v[q] - self.v[p])).astype(np.int64)
        z = cast('np.ndarray', self.depth)[v, u]
        valid = z > 0
        thin_hole = bool(self.thin_hole[v, u].any())
        if valid.sum() < config.free_space_min_pixels and not thin_hole:
            return False
        z, u, v = z[valid], u[valid], v[valid]
        K = self.K
        ray_x, ray_y = (u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]
        clusters = self.labels[[p, q]]
        tau = max(config.free_space_tau_m, config.free_space_sigmas * float(
            self.sigma[clusters].max()))
        behind = np.ones(len(z), bool)
        in_front = np.ones(len(z), bool)
        for k in clusters:
            n = self.planes[k]
            # Height above the plane of the pixel's back-projection, z (n . ray) + d; normals
            # face the camera: the camera side is positive, behind is negative.
            height = z * (n[0] * ray_x + n[1] * ray_y + n[2]) + n[3]
            behind &= height < -tau
            in_front &= height > tau
        if int(behind.sum()) >= config.free_space_min_pixels:
            return True
        # The edge of an object between two table pieces has thin holes too: an occluder on
        # the line means the holes are its edges, not a seam.
        return thin_hole and not in_front.any()


def _build_nearest_in_window(numba: Any) -> Callable[..., tuple[Any, ...]]:
    """
    Compile the window search of :meth:`BoundaryEvidence._pairs_near`.

    The compiled search finds the points of ``large`` inside the bounding box of ``small`` grown by
    ``window``, and each point of ``small``'s nearest among them closer than ``window`` (distance
    ``inf`` and index -1 for none), by comparing every pair. Returns ``(status, distance, index
    into large)``: status 0 when no point is inside, 1 when searched, 2 (nothing searched) when
    there are more than ``limit`` pairs and the caller's kd-tree decides.
    """

    @numba.njit(cache=True)  # type: ignore[untyped-decorator]
    def nearest_in_window(xyz: np.ndarray, small: np.ndarray, large: np.ndarray,
                          window: float,
                          limit: int) -> tuple[Any, ...]:  # pragma: no cover - compiled
        low = np.full(3, np.inf)
        high = np.full(3, -np.inf)
        for i in small:
            for c in range(3):
                low[c] = min(low[c], xyz[i, c])
                high[c] = max(high[c], xyz[i, c])
        inside = np.empty(len(large), np.int64)
        count = 0
        for j in range(len(large)):
            p = large[j]
            if (low[0] - window <= xyz[p, 0] <= high[0] + window
                    and low[1] - window <= xyz[p, 1] <= high[1] + window
                    and low[2] - window <= xyz[p, 2] <= high[2] + window):
                inside[count] = j
                count += 1
        distance = np.full(len(small), np.inf)
        nearest = np.full(len(small), -1, np.int64)
        if count == 0:
            return 0, distance, nearest
        if count * len(small) > limit:
            return 2, distance, nearest
        bound = window * window
        for i in range(len(small)):
            x, y, z = xyz[small[i], 0], xyz[small[i], 1], xyz[small[i], 2]
            best = bound
            for t in range(count):
                p = large[inside[t]]
                dx, dy, dz = xyz[p, 0] - x, xyz[p, 1] - y, xyz[p, 2] - z
                d = dx * dx + dy * dy + dz * dz
                if d < best:
                    best = d
                    nearest[i] = inside[t]
            if nearest[i] >= 0:
                distance[i] = np.sqrt(best)
        return 1, distance, nearest

    return cast('Callable[..., tuple[Any, ...]]', nearest_in_window)


@dataclass(frozen=True)
class _Pairs:
    """Boundary pairs: ``own[i]`` of the smaller group, ``other[i]`` its nearest other point."""

    own: np.ndarray
    other: np.ndarray
    distance: np.ndarray
    closest: float


_MIN_PIECE_POINTS = 10
"""Pieces of a cut cluster with fewer points are left out of the merge."""

_SPLIT_NEIGHBOURS = 6
"""Each point is linked to this many nearest points (3-D) for the seam split."""

_SPLIT_SAMPLES = 12
"""Pixels sampled on each link's image line (a line of up to this many pixels is walked
whole); longer links are not walked and do not connect."""


@dataclass(frozen=True)
class SeamSplit:
    """
    Input clusters cut at seams (:func:`split_at_seams`).

    Attributes
    ----------
    labels : (N,) cluster of each point in [0, K'), -1 where the input was -1 or the point
        fell into a piece of a cut cluster with fewer than ``_MIN_PIECE_POINTS`` points (such
        slivers along a seam would bridge it in the merge; the finish reassigns their points),
        or into a whole cluster of fewer than three.
    planes : (K', 4) the plane of each piece: its input cluster's where the cluster stayed
        whole, the piece's own least-squares plane where it was cut.
    parent : (K',) the input cluster of each piece.

    """

    labels: np.ndarray
    planes: np.ndarray
    parent: np.ndarray


def _unique_links_reference(neighbour: np.ndarray, own: np.ndarray) -> tuple[np.ndarray,
                                                                             np.ndarray]:
    """
    Return the links of the seam split, each once as (lower, higher) point index.

    The links are in the order of the lower point and then its list: every point to the points of
    ``neighbour`` (n, k) after itself (column 0) of its own cluster ``own`` (n,). A pair in both
    points' lists is kept from the lower point's. numpy; the reference of
    :func:`_build_unique_links`.
    """
    k = neighbour.shape[1]
    rows = np.repeat(np.arange(len(neighbour)), k - 1)
    cols = neighbour[:, 1:].reshape(-1)
    mutual = (neighbour[cols, 1:] == rows[:, None]).any(axis=1)
    link = (own[rows] == own[cols]) & ((rows < cols) | ~mutual)
    return np.minimum(rows[link], cols[link]), np.maximum(rows[link], cols[link])


def _build_unique_links(numba: Any) -> Callable[..., tuple[np.ndarray, np.ndarray]]:
    """Compile :func:`_unique_links_reference` (same links, same order)."""

    @numba.njit(cache=True)  # type: ignore[untyped-decorator]
    def unique_links(neighbour: np.ndarray, own: np.ndarray) -> tuple[
            np.ndarray, np.ndarray]:  # pragma: no cover - compiled
        n, k = neighbour.shape
        rows = np.empty(n * (k - 1), np.int64)
        cols = np.empty(n * (k - 1), np.int64)
        count = 0
        for r in range(n):
            for j in range(1, k):
                c = neighbour[r, j]
                if own[c] != own[r]:
                    continue
                if c < r:  # kept from c's list if r is in it
                    mutual = False
                    for i in range(1, k):
                        if neighbour[c, i] == r:
                            mutual = True
                            break
                    if mutual:
                        continue
                rows[count], cols[count] = min(r, c), max(r, c)
                count += 1
        return rows[:count], cols[:count]

    return cast('Callable[..., tuple[np.ndarray, np.ndarray]]', unique_links)


@dataclass(frozen=True)
class _Links:
    """
    The links the seam split walks.

    Start pixel, step to the other end, its cluster's plane and the free-space margin τ, all
    (m,) or (m, 4).
    """

    u: np.ndarray
    v: np.ndarray
    du: np.ndarray
    dv: np.ndarray
    length: np.ndarray
    plane: np.ndarray
    tau: np.ndarray


def _walk_links_reference(links: _Links, seams: DepthSeams, K: np.ndarray,
                          skip: np.ndarray) -> np.ndarray:
    """
    Tell which links (m,) bool cross a seam.

    A link crosses a seam where its image line, or one of the two lines a pixel either side
    of it, crosses a thin hole or a pixel more than τ behind the plane. Links in
    ``skip`` are not walked (False). numpy, links of one length at a time; the reference of
    the compiled walk (:func:`_build_walk`).
    """
    depth = seams.depth
    height_px, width_px = depth.shape
    camera = np.asarray(K, dtype=np.float64)
    fx, fy, cx, cy = camera[0, 0], camera[1, 1], camera[0, 2], camera[1, 2]
    # Per pixel column and row, the ray's x and y at z = 1; flat images for one gather each.
    ray_x = (np.arange(width_px) - cx) / fx
    ray_y = (np.arange(height_px) - cy) / fy
    flat_depth, flat_hole = depth.reshape(-1), seams.thin_hole.reshape(-1)
    crossed = np.zeros(len(links.u), bool)
    # The line and its two neighbours one pixel across it: a seam with a one-pixel break
    # (a gap pixel that measured the top's own depth) still cuts. The three lines of a link
    # as one (3, steps + 1) block.
    shifts = np.array([0, -1, 1])
    for steps in np.unique(links.length[~skip]):
        walk = np.flatnonzero(~skip & (links.length == steps))
        t = np.arange(0, int(steps) + 1) / max(int(steps), 1)  # the ends too (their sides)
        du, dv = links.du[walk], links.dv[walk]
        mostly_across = np.abs(du) >= np.abs(dv)  # horizontal: shift up/down
        line_u0 = np.rint(links.u[walk, None] + t * du[:, None]).astype(np.int64)
        line_v0 = np.rint(links.v[walk, None] + t * dv[:, None]).astype(np.int64)
        across = shifts[None, :, None] * mostly_across[:, None, None]
        line_v = np.clip(line_v0[:, None, :] + across, 0, height_px - 1)
        line_u = np.clip(line_u0[:, None, :] + shifts[None, :, None] - across, 0,
                         width_px - 1)
        pixel = line_v * width_px + line_u
        z = flat_depth[pixel]
        n = links.plane[walk][:, None, None, :]
        # Height above the plane of the pixel's back-projection, z (n . ray) + d.
        height = z * (n[..., 0] * ray_x[line_u] + n[..., 1] * ray_y[line_v] + n[..., 2]) \
            + n[..., 3]
        behind = (z > 0) & (height < -links.tau[walk, None, None])
        crossed[walk] = (flat_hole[pixel] | behind).any(axis=(1, 2))
    return crossed


def _build_walk(numba: Any) -> Callable[..., None]:
    """Compile :func:`_walk_links_reference`: it sets ``cut[i]`` of each link it cuts."""

    @numba.njit(cache=True)  # type: ignore[untyped-decorator]
    def walk(depth: np.ndarray, hole: np.ndarray, fx: float, fy: float, cx: float, cy: float,
             u: np.ndarray, v: np.ndarray, du: np.ndarray, dv: np.ndarray,
             length: np.ndarray, plane: np.ndarray, tau: np.ndarray,
             cut: np.ndarray) -> None:  # pragma: no cover - compiled
        height_px, width_px = depth.shape
        for i in range(len(u)):
            if cut[i]:
                continue
            steps = length[i]
            span = max(steps, 1)
            across = abs(du[i]) >= abs(dv[i])
            nx, ny, nz, d = plane[i, 0], plane[i, 1], plane[i, 2], plane[i, 3]
            crossed = False
            for k in range(steps + 1):
                t = k / span
                pu0 = np.int64(np.rint(u[i] + t * du[i]))
                pv0 = np.int64(np.rint(v[i] + t * dv[i]))
                pv: Any  # np.int64, clipped to the image below
                pu: Any
                for shift in (0, -1, 1):
                    pv, pu = (pv0 + shift, pu0) if across else (pv0, pu0 + shift)
                    pv = min(max(pv, 0), height_px - 1)
                    pu = min(max(pu, 0), width_px - 1)
                    if hole[pv, pu]:
                        crossed = True
                        break
                    z = depth[pv, pu]
                    if z > 0 and (z * (nx * ((pu - cx) / fx) + ny * ((pv - cy) / fy) + nz) + d
                                  < -tau[i]):
                        crossed = True
                        break
                if crossed:
                    break
            cut[i] = crossed

    return cast('Callable[..., None]', walk)


def split_at_seams(xyz: np.ndarray, pixel_index: np.ndarray, labels: np.ndarray,
                   planes: np.ndarray, depth_m: np.ndarray, K: np.ndarray,
                   config: BoundaryConfig | None = None,
                   seams: DepthSeams | None = None) -> SeamSplit:
    """
    Cut every cluster into the pieces that no seam of the depth image separates.

    A sub-plane cluster (a nearest-seed cell, about 3 cm across) that lies on the tops of two
    touching boxes of one height passes RANSAC as one plane, and no merge ever looks at the
    seam inside it. Here each point is linked to its nearest points of the same cluster; a
    link is cut when its image line on the full-resolution depth, or one of the two lines a
    pixel either side of it, crosses a thin hole (:attr:`DepthSeams.thin_hole`: depth cameras
    lose most pixels of a narrow gap) or a pixel more than τ behind the cluster's plane (the
    sides of the boxes, or the table, seen through the gap; τ as for free space, from the
    cluster's own noise). The pieces are the connected components of the links left. A hole
    or a noisy pixel inside a surface cuts a few links but seldom a whole line of them, and a
    piece cut off that way meets the same evidence in the merge, which asks for it on a share
    of the lines along the boundary, not on one.

    ``xyz`` (N, 3), ``pixel_index`` (N,) flat pixels of ``depth_m`` (H, W), ``labels`` (N,)
    in [-1, K), ``planes`` (K, 4) facing the camera, ``K`` (3, 3) the intrinsics.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    config = config if config is not None else BoundaryConfig()
    xyz = np.asarray(xyz, dtype=np.float64)
    labels = np.asarray(labels, np.int64)
    planes = np.asarray(planes, dtype=np.float64)
    inside = np.flatnonzero(labels >= 0)
    if len(inside) < 2:
        return SeamSplit(labels.copy(), planes.copy(), np.arange(len(planes)))
    seams = seams if seams is not None else DepthSeams(depth_m, K, config)
    v, u = np.divmod(np.asarray(pixel_index, np.int64)[inside], seams.depth.shape[1])
    k = min(_SPLIT_NEIGHBOURS + 1, len(inside))
    _, neighbour = cKDTree(xyz[inside]).query(xyz[inside], k=k, workers=-1)
    own = labels[inside]
    unique_links = kernel(_build_unique_links)
    if unique_links is None:
        rows, cols = _unique_links_reference(neighbour, own)
    else:
        rows, cols = unique_links(np.ascontiguousarray(neighbour, np.int64), own)
    du, dv = u[cols] - u[rows], v[cols] - v[rows]
    length = np.maximum(np.abs(du), np.abs(dv))
    short = length <= _SPLIT_SAMPLES
    rows, cols, du, dv, length = rows[short], cols[short], du[short], dv[short], length[short]
    sigma = cluster_noise(xyz, labels, planes, config.noise)
    plane = planes[own[rows]]
    # A step along the link: its ends at heights above the plane that the camera's noise
    # cannot explain (a tray or a box a few millimetres taller, inside RANSAC's band).
    ends = np.einsum('ni,ni->n', xyz[inside[rows]] - xyz[inside[cols]], plane[:, :3])
    jump = config.split_jump_sigmas * np.sqrt(2.0) * config.noise.sigma_m(xyz[inside[rows], 2])
    cut = np.abs(ends) > jump
    tau = np.maximum(config.free_space_tau_m, config.free_space_sigmas * sigma[own[rows]])
    links = _Links(u[rows], v[rows], du, dv, length, plane, tau)
    walk = kernel(_build_walk)
    if walk is None:
        cut |= _walk_links_reference(links, seams, K, cut)
    else:
        camera = np.asarray(K, dtype=np.float64)
        walk(seams.depth, seams.thin_hole, float(camera[0, 0]), float(camera[1, 1]),
             float(camera[0, 2]), float(camera[1, 2]), links.u, links.v, links.du, links.dv,
             links.length, links.plane, links.tau, cut)
    rows, cols = rows[~cut], cols[~cut]
    graph = coo_matrix((np.ones(len(rows), np.int8), (rows, cols)),
                       shape=(len(inside), len(inside)))
    _, component = connected_components(graph, directed=False)
    # A piece is a (cluster, component) pair; numbered by cluster, then first point.
    key = own * (int(component.max()) + 1) + component
    unique, first, piece = np.unique(key, return_index=True, return_inverse=True)
    sizes = np.bincount(piece, minlength=len(unique))
    order = np.lexsort((first, own[first]))
    # A cluster that no seam crosses stays whole, whatever its size.
    whole = np.bincount(own[first], minlength=len(planes))[own[first]] == 1
    kept = order[(sizes[order] >= _MIN_PIECE_POINTS) | (whole[order] & (sizes[order] >= 3))]
    number = np.full(len(unique), -1, np.int64)
    number[kept] = np.arange(len(kept))
    out = np.full(len(labels), -1, np.int64)
    out[inside] = number[piece]
    parent = own[first[kept]]
    # Clusters with no piece left (all fragments too small) keep no row. A piece of
    # a cluster that was cut gets its own least-squares plane: the cluster's RANSAC plane may
    # lean across the step it straddled (both levels inside its band).
    piece_planes = planes[parent].copy()
    cut_apart = np.bincount(parent, minlength=len(planes))[parent] > 1
    if cut_apart.any():
        fitted = fit_planes_by_label(xyz, out, len(parent))
        refit = cut_apart & is_valid_plane(fitted)  # degenerate pieces keep the cluster's
        piece_planes[refit] = fitted[refit]
    return SeamSplit(out, piece_planes, parent)

