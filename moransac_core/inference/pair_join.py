"""
The learned merge decision: one pair classifier that parts and joins groups of clusters.

Algorithm 2 and the boundary rules leave one face in several groups when any rule parts them
(a seam split's sliver, a colour edge across a print, a far piece of a floor just outside δ),
and every hand rule that joins more also joins two objects' faces. One classifier, asked
"are these two groups one face?", answers both ways:

Part
    In the merge, every merge Algorithm 2 and the boundary rules allow is asked about as well
    (``MORansacSegmenter``'s veto); below ``part_probability`` the two groups stay apart
    (touching tops of two boxes of one height that no seam shows, a print's edge).
Join
    After the merge, every two groups that touch are asked about; at ``join_probability`` or
    more they are joined (below), the fragments of one face that the rules left apart.

Candidates
    Two groups are a candidate pair when a sample of one has, among its 6 nearest samples, one
    of the other closer than ``adjacency_spacings`` sample spacings (the spacing of the
    samples on the image at that depth, in metres): the groups touch. Those point pairs are
    the pair's *border entries*.

Features (:data:`FEATURES`, the smaller group first)
    Sizes, border length, the angle of the two planes, each group's points against the other's
    plane, the least-squares fit of their union, depth steps, normal angles, gaps and CIELAB
    colour differences across the border, the share of border lines that cross free space or a
    thin hole of the depth image (the seam test of
    :meth:`~moransac_core.inference.boundaries.BoundaryEvidence.separated`), depth and extents.
    Every residual is in units of the groups' own noise σ (:func:`~.boundaries.cluster_noise`,
    never below the camera's σ(z)), every length in sample spacings, so that one model serves
    every depth and camera.

Model
    Gradient-boosted trees (scikit-learn's ``HistGradientBoostingClassifier``), trained on
    exact synthetic face labels by ``scripts/train_pair_join.py`` and shipped as plain arrays
    (``moransac_core/weights/pair_join.npz``): :class:`PairModel` walks them, compiled or in
    numpy (the same sums in the same order), the same on every machine and scikit-learn
    version.

Joins
    Pairs with probability at least ``join_probability`` are joined in decreasing probability
    (ties by group ids), each join of two components allowed only while their union stays one
    plane: 90 % of each component's sample points lie within ``max_union_sigmas`` σ of the
    union's least-squares plane, σ the noise of the sample's own sub-plane cluster (its
    measured spread, never below the camera's σ(z): a small facet of a curved side spreads
    little, where a merged group's spread would grow with every join), so that a chain of
    joins cannot walk round a cylinder or from a box top onto the table.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, cast

import numpy as np
from scipy.spatial import cKDTree

from moransac_core.config_checks import check_limits, limited
from moransac_core.errors import ConfigError
from moransac_core.geometry.noise import DepthNoise
from moransac_core.geometry.planes import label_moments, planes_from_moments
from moransac_core.jit import kernel

__all__ = [
    'DEFAULT_MODEL',
    'FEATURES',
    'GUARD_SHARE',
    'SWITCH',
    'PairCandidates',
    'PairFeatures',
    'PairJoinConfig',
    'PairModel',
    'join_groups',
    'load_pair_model',
    'pair_candidates',
]

DEFAULT_MODEL = Path(__file__).resolve().parents[1] / 'weights' / 'pair_join.npz'
"""The shipped pair classifier."""

SWITCH = {'auto': None, 'always': True, 'never': False}
"""The names of ``PairJoinConfig.enabled`` for a command line or a ROS parameter (``auto``: with
the network only; no on/off, which a ROS parameter would read as a bool)."""

FEATURES = (
    'log_points_small', 'log_points_large', 'log_border', 'border_per_sqrt_small',
    'plane_angle_deg', 'small_on_large_sigmas', 'large_on_small_sigmas', 'union_rms_sigmas',
    'small_rms_sigmas', 'large_rms_sigmas', 'border_step_sigmas', 'border_normal_deg',
    'border_gap_spacings', 'border_delta_e', 'group_delta_e', 'seam_share', 'depth_m',
    'log_extent_small', 'log_extent_large',
)
"""The pair features, in the model's column order (see the module docstring)."""

_SAMPLE_PER_CLUSTER = 16
"""Points of each input cluster measured against the other group's plane."""

_SEAM_LINES = 16
"""Border entries per pair whose image lines are walked for the seam share."""

_NEIGHBOURS = 6
"""Nearest samples looked at for the border entries."""

GUARD_SHARE = 0.9
"""The share of a component's sample points the join's guard asks to lie on the union's plane."""

_COLLINEAR_M2 = 1e-10
"""A point set whose middle variance is below this (a 10 µm spread, m²) is a line: no plane."""


@dataclass(frozen=True)
class PairJoinConfig:
    """
    The learned merge decision: the part in the merge, the join after it (module docstring).

    Attributes
    ----------
    enabled : True: join; False: not; None: with the network (``mo-ransac``,
        ``mo-ransac-depth``), not for the no-network ablation ``fps-postprocess``.
    model_path : The classifier's arrays; None: :data:`DEFAULT_MODEL`.
    join_probability : After the merge, join touching groups the classifier gives at least
        this probability of one face.
    part_probability : In the merge, part two groups Algorithm 2 and the boundary rules would
        join when the classifier gives them less than this probability of one face (0: never).
    max_union_sigmas : A join is allowed while 90 % of each component's sample points lie
        within this many σ of the plane of the union, σ the noise of the sample's own input
        cluster (never below the camera's σ(z)).
    adjacency_spacings : Two groups meet where their samples are closer than this many
        sample spacings at that depth.
    rules : Whether the boundary rules veto merges (beside the learned part); False: the
        learned part alone parts what Algorithm 2 allows (the seam split before the merge
        still runs; without the learned part nothing then parts).

    """

    enabled: bool | None = None
    model_path: str | Path | None = None
    join_probability: float = limited(0.7, low=0.0, high=1.0, high_open=True)
    part_probability: float = limited(0.2, low=0.0, high=1.0, high_open=True)
    max_union_sigmas: float = limited(3.0, low=0.0, high=100.0, low_open=True)
    adjacency_spacings: float = limited(2.5, low=0.5, high=20.0)
    rules: bool = True

    def __post_init__(self) -> None:
        if self.enabled is not None and not isinstance(self.enabled, bool):
            raise ConfigError(f'PairJoinConfig.enabled must be None or a bool, got '
                              f'{self.enabled!r}')
        if not isinstance(self.rules, bool):
            raise ConfigError(f'PairJoinConfig.rules must be a bool, got {self.rules!r}')
        if self.model_path is not None and not isinstance(self.model_path, (str, Path)):
            raise ConfigError(f'PairJoinConfig.model_path must be None or a path, got '
                              f'{self.model_path!r}')
        check_limits(self)

    def active(self, uses_network: bool) -> bool:
        """Whether the join runs for a method that does (or does not) use the network."""
        return uses_network if self.enabled is None else self.enabled

    def resolved_model_path(self) -> Path:
        """``model_path`` or the shipped model."""
        return DEFAULT_MODEL if self.model_path is None else Path(self.model_path)


# --- the model -------------------------------------------------------------------------------


@dataclass(frozen=True)
class PairModel:
    """
    Gradient-boosted trees as arrays; :meth:`probability` is their sigmoid output.

    Attributes
    ----------
    feature, threshold, left, right, value : (T, M) per tree and node: the split feature, the
        split value (go left when ``x <= threshold``), the children, the leaf value.
    leaf : (T, M) bool, whether the node is a leaf.
    missing_left : (T, M) bool, where a NaN feature goes.
    baseline : The raw score before any tree.
    features : Column names (must equal :data:`FEATURES`).
    recipe : How the model was trained (the command, data and scores), for the record.

    """

    feature: np.ndarray
    threshold: np.ndarray
    left: np.ndarray
    right: np.ndarray
    value: np.ndarray
    leaf: np.ndarray
    missing_left: np.ndarray
    baseline: float
    features: tuple[str, ...] = FEATURES
    recipe: str = ''
    depth: int = field(default=0)

    @classmethod
    def from_sklearn(cls, classifier: Any, recipe: str = '') -> PairModel:
        """Copy a fitted binary ``HistGradientBoostingClassifier`` into arrays."""
        trees = [predictors[0].nodes for predictors in classifier._predictors]
        width = max(len(nodes) for nodes in trees)

        def stack(name: str, dtype: Any, fill: Any) -> np.ndarray:
            out = np.full((len(trees), width), fill, dtype=dtype)
            for t, nodes in enumerate(trees):
                out[t, :len(nodes)] = nodes[name]
            return out

        depth = int(max(int(nodes['depth'].max()) for nodes in trees))
        return cls(stack('feature_idx', np.int64, 0), stack('num_threshold', np.float64, 0.0),
                   stack('left', np.int64, 0), stack('right', np.int64, 0),
                   stack('value', np.float64, 0.0), stack('is_leaf', bool, True),
                   stack('missing_go_to_left', bool, True),
                   float(np.asarray(classifier._baseline_prediction).reshape(-1)[0]),
                   FEATURES, recipe, depth)

    def save(self, path: Path) -> None:
        """Write the arrays to ``path`` (.npz)."""
        np.savez_compressed(path, feature=self.feature, threshold=self.threshold,
                            left=self.left, right=self.right, value=self.value, leaf=self.leaf,
                            missing_left=self.missing_left, baseline=self.baseline,
                            features=np.array(self.features), recipe=np.array(self.recipe),
                            depth=self.depth)

    @classmethod
    def load(cls, path: Path) -> PairModel:
        """Read a model written by :meth:`save`; ConfigError when it is not one."""
        try:
            with np.load(path, allow_pickle=False) as data:
                model = cls(data['feature'], data['threshold'], data['left'], data['right'],
                            data['value'], data['leaf'].astype(bool),
                            data['missing_left'].astype(bool), float(data['baseline']),
                            tuple(str(name) for name in data['features']),
                            str(data['recipe']), int(data['depth']))
        except (OSError, KeyError, ValueError) as error:
            raise ConfigError(f'cannot read the pair classifier {path}: {error}') from error
        if model.features != FEATURES:
            raise ConfigError(f'the pair classifier {path} takes features {model.features}, '
                              f'this version computes {FEATURES}')
        why = model._malformed()
        if why:
            raise ConfigError(f'cannot read the pair classifier {path}: {why}')
        return model

    def _malformed(self) -> str:
        """Why the arrays cannot be walked safely ('' when they can)."""
        arrays = (self.feature, self.threshold, self.left, self.right, self.value, self.leaf,
                  self.missing_left)
        shape = self.feature.shape
        if len(shape) != 2 or not shape[0] or not shape[1] or any(
                array.shape != shape for array in arrays):
            return 'the tree arrays are not all (trees, nodes) of one shape'
        inner = ~self.leaf
        nodes = shape[1]
        if ((self.left[inner] <= 0) | (self.left[inner] >= nodes) | (self.right[inner] <= 0)
                | (self.right[inner] >= nodes)).any():
            return 'a child index lies outside its tree'
        if ((self.feature[inner] < 0) | (self.feature[inner] >= len(FEATURES))).any():
            return 'a split names a feature that does not exist'
        if not (np.isfinite(self.value).all() and np.isfinite(self.baseline)):
            return 'a leaf value is not finite'
        return ''

    def probability(self, x: np.ndarray) -> np.ndarray:
        """Probability (P,) that each row of ``x`` (P, F) is one face."""
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != len(self.features):
            raise ValueError(f'x must be (P, {len(self.features)}), got {x.shape}')
        compiled = kernel(_build_forest)
        if compiled is not None:
            raw = compiled(np.ascontiguousarray(x), self.feature, self.threshold, self.left,
                           self.right, self.value, self.leaf, self.missing_left, self.baseline)
        else:
            raw = self.raw_reference(x)
        return cast('np.ndarray', 1.0 / (1.0 + np.exp(-raw)))

    def raw_reference(self, x: np.ndarray) -> np.ndarray:
        """Return the raw scores (P,) in numpy: trees walked level by level, summed in order."""
        trees = np.arange(len(self.feature))[:, None]
        rows = np.arange(len(x))[None, :]
        node = np.zeros((len(self.feature), len(x)), np.int64)
        for _ in range(self.depth + 1):
            feature = self.feature[trees, node]
            sample = x[rows, feature]
            go_left = np.where(np.isnan(sample), self.missing_left[trees, node],
                               sample <= self.threshold[trees, node])
            step = np.where(go_left, self.left[trees, node], self.right[trees, node])
            node = np.where(self.leaf[trees, node], node, step)
        leaves = self.value[trees, node]
        raw = np.full(len(x), self.baseline)
        for tree in range(len(leaves)):  # in tree order, as the compiled walk sums
            raw += leaves[tree]
        return raw


def _build_forest(numba: Any) -> Callable[..., np.ndarray]:
    """:meth:`PairModel.raw_reference` compiled: each row walks each tree to its leaf."""

    @numba.njit(cache=True)  # type: ignore[untyped-decorator]
    def forest(x: np.ndarray, feature: np.ndarray, threshold: np.ndarray, left: np.ndarray,
               right: np.ndarray, value: np.ndarray, leaf: np.ndarray,
               missing_left: np.ndarray, baseline: float) -> np.ndarray:  # pragma: no cover
        out = np.full(x.shape[0], baseline)
        for row in range(x.shape[0]):
            total = baseline
            for tree in range(feature.shape[0]):
                node = 0
                while not leaf[tree, node]:
                    sample = x[row, feature[tree, node]]
                    if np.isnan(sample):
                        go_left = missing_left[tree, node]
                    else:
                        go_left = sample <= threshold[tree, node]
                    node = left[tree, node] if go_left else right[tree, node]
                total += value[tree, node]
            out[row] = total
        return out

    return cast('Callable[..., np.ndarray]', forest)


@lru_cache(maxsize=4)
def _load_cached(path: str, mtime_ns: int) -> PairModel:
    return PairModel.load(Path(path))


def load_pair_model(path: Path) -> PairModel:
    """Load (once per file version) the classifier at ``path``; ConfigError when missing."""
    if not path.is_file():
        raise ConfigError(f'no pair classifier at {path} (train one with '
                          'scripts/train_pair_join.py, or disable the learned join)')
    return _load_cached(str(path.resolve()), path.stat().st_mtime_ns)


# --- pair features ---------------------------------------------------------------------------


def _pooled(na: float, mean_a: np.ndarray, cov_a: np.ndarray, nb: float, mean_b: np.ndarray,
            cov_b: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Return the count, mean and covariance of the union of two point sets from theirs."""
    n = na + nb
    mean = (na * mean_a + nb * mean_b) / max(n, 1.0)
    da, db = mean_a - mean, mean_b - mean
    cov = (na * (cov_a + np.outer(da, da)) + nb * (cov_b + np.outer(db, db))) / max(n, 1.0)
    return n, mean, cov


def _fixed_samples(labels: np.ndarray, count: int, size: int) -> np.ndarray:
    """(count, size) point indices of each label, spread evenly over its points (repeats)."""
    inside = np.flatnonzero(labels >= 0)
    if not len(inside):
        return np.zeros((count, size), np.int64)
    order = inside[np.argsort(labels[inside], kind='stable')]
    sizes = np.bincount(labels[inside], minlength=count)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    step = (np.arange(size) + 0.5) / size
    offset = np.minimum((step[None, :] * sizes[:, None]).astype(np.int64),
                        np.maximum(sizes[:, None] - 1, 0))
    return cast('np.ndarray', order[np.minimum(starts[:, None] + offset, len(order) - 1)])


class PairFeatures:
    """
    The :data:`FEATURES` of any two groups of one cloud's input clusters.

    Built once per cloud from its sub-plane clusters (the merge's input: labels, planes);
    :meth:`features` then measures two groups, each given as the ids of its input clusters,
    from the clusters' moments, samples and the border entries between them, so that the
    merge's veto and the join after it ask the same question the same way.

    Parameters
    ----------
    xyz, rgb, normals : (N, 3) the cloud's points (metres), colours in [0, 1], normals.
    labels : (N,) input cluster of every point in [-1, K) (-1: in none).
    planes : (K, 4) the input clusters' planes.
    focal_px : The camera's focal length in pixels; with ``image_pixels``, the sample spacing.
    image_pixels : Pixels of the source image (the samples' spacing is sqrt(pixels / N) px).
    config : ``adjacency_spacings`` sets where two clusters meet.
    evidence : The merge's boundary evidence on the same clusters, for the seam share (None:
        NaN).
    noise : The camera's σ(z), the floor of every cluster's measured noise.

    """

    def __init__(self, xyz: np.ndarray, rgb: np.ndarray, normals: np.ndarray,
                 labels: np.ndarray, planes: np.ndarray, focal_px: float, image_pixels: float,
                 config: PairJoinConfig, evidence: Any = None,
                 noise: DepthNoise | None = None) -> None:
        from moransac_core.inference.boundaries import (
            cluster_noise,
            group_medians,
            rgb_to_lab,
        )

        self.xyz = np.asarray(xyz, dtype=np.float64)
        self.labels = np.asarray(labels, np.int64)
        self.count = count = len(planes)
        self.evidence = evidence if evidence is not None and getattr(
            evidence, 'depth', None) is not None else None
        counts, centroids, covariances = label_moments(self.xyz, self.labels, count)
        self.counts = counts.astype(np.float64)
        self.reference = self.xyz.mean(axis=0) if len(self.xyz) else np.zeros(3)
        mean = centroids - self.reference
        self.first = self.counts[:, None] * mean
        self.second = self.counts[:, None, None] * (covariances + mean[:, :, None]
                                                    * mean[:, None, :])
        self.sigma = cluster_noise(self.xyz, self.labels, planes,
                                   noise if noise is not None else DepthNoise())
        inside = np.flatnonzero(self.labels >= 0)
        lab = rgb_to_lab(np.asarray(rgb, dtype=np.float64))
        self.lab = np.stack([np.nan_to_num(group_medians(self.labels[inside], lab[inside, c],
                                                         count)) for c in range(3)], axis=1)
        self.samples = _fixed_samples(self.labels, count, _SAMPLE_PER_CLUSTER)
        self.spacing_per_m = np.sqrt(image_pixels / max(len(self.xyz), 1)) / focal_px
        # Border entries: a point and one of its nearest samples in another cluster, close.
        own = other = np.zeros(0, np.int64)
        distance = np.zeros(0)
        if len(inside) >= 2 and count >= 2:
            points = self.xyz[inside]
            k = min(_NEIGHBOURS + 1, len(inside))
            reach = config.adjacency_spacings * self.spacing_per_m * points[:, 2]
            # Capped at the widest reach (the search prunes there; the misses come back as
            # index len(points) at an infinite distance, which no reach keeps).
            dist, near = cKDTree(points).query(points, k=k, workers=-1,
                                               distance_upper_bound=float(reach.max()))
            first = np.repeat(np.arange(len(inside)), k)
            second = np.minimum(near.reshape(-1), len(inside) - 1)
            dist = dist.reshape(-1)
            reach = reach[first]
            ca, cb = self.labels[inside[first]], self.labels[inside[second]]
            keep = (ca < cb) & (dist < reach)
            # Sorted by (own cluster, other cluster): the entries of two clusters are a slice.
            order = np.argsort(ca[keep] * count + cb[keep], kind='stable')
            own = inside[first[keep]][order]
            other = inside[second[keep]][order]
            distance = dist[keep][order]
        self.own, self.other = own, other
        self.own_cluster, self.other_cluster = self.labels[own], self.labels[other]
        keys = self.own_cluster * count + self.other_cluster
        flat = np.arange(count * count)
        self._start = np.searchsorted(keys, flat, side='left').reshape(count, count)
        self._stop = np.searchsorted(keys, flat, side='right').reshape(count, count)
        cos = np.abs(np.einsum('ni,ni->n', normals[own], normals[other]))
        self.normal_deg = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))
        self.gap = distance / (self.spacing_per_m * np.maximum(self.xyz[own, 2], 1e-6))
        self.delta_e = np.linalg.norm(lab[own] - lab[other], axis=1)
        # Whether an entry's image line crosses a gap depends on its two input clusters only:
        # walked once, on first use (-1: not yet).
        self._crossed = np.full(len(own), -1, np.int8)

    def _border(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Return the indices of the border entries between clusters ``a`` and ``b``."""
        low = np.minimum.outer(a, b).reshape(-1)
        high = np.maximum.outer(a, b).reshape(-1)
        start, stop = self._start[low, high], self._stop[low, high]
        size = stop - start
        held = size > 0
        if not held.any():
            return np.zeros(0, np.int64)
        start, size = start[held], size[held]
        offsets = np.repeat(start - np.concatenate([[0], np.cumsum(size)[:-1]]), size)
        return cast('np.ndarray', offsets + np.arange(int(size.sum())))

    def _moments(self, clusters: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        n = float(self.counts[clusters].sum())
        mean = self.first[clusters].sum(axis=0) / max(n, 1.0)
        cov = self.second[clusters].sum(axis=0) / max(n, 1.0) - np.outer(mean, mean)
        return n, mean + self.reference, cov

    def touching(self, groups: np.ndarray) -> np.ndarray:
        """Return the (P, 2) pairs of groups that meet (``groups``: (K,) group of each cluster)."""
        ga, gb = groups[self.own_cluster], groups[self.other_cluster]
        low, high = np.minimum(ga, gb), np.maximum(ga, gb)
        keep = low != high
        count = int(groups.max(initial=0)) + 1
        keys = np.unique(low[keep] * count + high[keep])
        return np.stack([keys // count, keys % count], axis=1)

    def features(self, clusters_a: np.ndarray, clusters_b: np.ndarray) -> np.ndarray:
        """Return the (len(FEATURES),) features of the groups of input clusters ``a``, ``b``."""
        a = np.asarray(clusters_a, np.int64)
        b = np.asarray(clusters_b, np.int64)
        na, mean_a, cov_a = self._moments(a)
        nb, mean_b, cov_b = self._moments(b)
        if na > nb or (na == nb and len(a) and len(b) and a.min() > b.min()):
            a, b, na, nb, mean_a, mean_b, cov_a, cov_b = b, a, nb, na, mean_b, mean_a, cov_b, cov_a
        out = np.full(len(FEATURES), np.nan)
        sigma_a = float(self.sigma[a] @ self.counts[a]) / max(na, 1.0)
        sigma_b = float(self.sigma[b] @ self.counts[b]) / max(nb, 1.0)
        _, _, cov = _pooled(na, mean_a, cov_a, nb, mean_b, cov_b)
        # One eigen-decomposition for both groups' planes and their union's fit.
        values, vectors = np.linalg.eigh(np.stack([cov_a, cov_b, cov]))
        rms = np.sqrt(np.maximum(values[:, 0], 0.0))
        border = self._border(a, b)
        out[0], out[1] = np.log10(max(na, 1.0)), np.log10(max(nb, 1.0))
        out[2] = np.log10(1.0 + len(border))
        out[3] = len(border) / np.sqrt(max(na, 1.0))
        # A plane needs three points that are not on one line (the middle eigenvalue > 0).
        planar = min(na, nb) >= 3 and bool((values[:2, 1] > _COLLINEAR_M2).all())
        if planar:
            normal_a, normal_b = vectors[0, :, 0], vectors[1, :, 0]
            offset_a, offset_b = -float(normal_a @ mean_a), -float(normal_b @ mean_b)
            out[4] = float(np.degrees(np.arccos(min(abs(float(normal_a @ normal_b)), 1.0))))
            points_a = self.xyz[self.samples[a].reshape(-1)]
            points_b = self.xyz[self.samples[b].reshape(-1)]
            out[5] = float(np.median(np.abs(points_a @ normal_b + offset_b))) / sigma_b
            out[6] = float(np.median(np.abs(points_b @ normal_a + offset_a))) / sigma_a
        out[7] = float(rms[2]) / max(sigma_a, sigma_b)
        out[8] = float(rms[0]) / sigma_a
        out[9] = float(rms[1]) / sigma_b
        if len(border):
            # Each border point against the other group's plane (NaN without planes).
            step = np.full(len(border), np.nan)
            if planar:
                in_a = np.zeros(self.count, bool)
                in_a[a] = True
                own_a = in_a[self.own_cluster[border]]
                side_a = np.where(own_a, self.own[border], self.other[border])
                side_b = np.where(own_a, self.other[border], self.own[border])
                step = 0.5 * (np.abs(self.xyz[side_a] @ normal_b + offset_b) / sigma_b
                              + np.abs(self.xyz[side_b] @ normal_a + offset_a) / sigma_a)
            out[10:14] = np.median(np.stack([step, self.normal_deg[border], self.gap[border],
                                             self.delta_e[border]]), axis=1)
        lab_a = self.counts[a] @ self.lab[a] / max(na, 1.0)
        lab_b = self.counts[b] @ self.lab[b] / max(nb, 1.0)
        out[14] = float(np.linalg.norm(lab_a - lab_b))
        if self.evidence is not None and len(border):
            walked = border[np.linspace(0, len(border) - 1, min(_SEAM_LINES, len(border)))
                            .round().astype(np.int64)]
            new = walked[self._crossed[walked] < 0]
            if len(new):
                self._crossed[new] = self.evidence._gaps(self.own[new], self.other[new])
            out[15] = float(self._crossed[walked].mean())
        out[16] = max(float(mean_a[2]), float(mean_b[2]))
        out[17] = 0.5 * np.log10(max(float(np.trace(cov_a)), 1e-12))
        out[18] = 0.5 * np.log10(max(float(np.trace(cov_b)), 1e-12))
        return out

    def group_moments(self, groups: np.ndarray, count: int) -> tuple[
            np.ndarray, np.ndarray, np.ndarray]:
        """Return the counts, centroids and covariances of each group of clusters."""
        counts = np.bincount(groups, weights=self.counts, minlength=count)
        first = np.zeros((count, 3))
        second = np.zeros((count, 3, 3))
        np.add.at(first, groups, self.first)
        np.add.at(second, groups, self.second)
        n = np.maximum(counts, 1.0)
        mean = first / n[:, None]
        cov = second / n[:, None, None] - mean[:, :, None] * mean[:, None, :]
        return counts, mean + self.reference, cov


@dataclass(frozen=True)
class PairCandidates:
    """
    Touching group pairs of one cloud and their features.

    Attributes
    ----------
    pairs : (P, 2) int64 group ids.
    features : (P, len(FEATURES)) float64.
    counts, centroids, covariances : the groups' moments (G,), (G, 3), (G, 3, 3).
    samples : per group, (n, 3) sample points (its input clusters' samples), for the guard.
    sample_sigma : per group, (n,) the noise σ of each sample's input cluster.

    """

    pairs: np.ndarray
    features: np.ndarray
    counts: np.ndarray
    centroids: np.ndarray
    covariances: np.ndarray
    samples: tuple[np.ndarray, ...]
    sample_sigma: tuple[np.ndarray, ...]


def pair_candidates(index: PairFeatures, cluster_group: np.ndarray,
                    count: int) -> PairCandidates:
    """
    Find the touching pairs of the merge's groups and measure their features.

    ``cluster_group`` (K,): the group of every input cluster of ``index`` (``MergeResult
    .group``), ``count`` the number of groups.
    """
    cluster_group = np.asarray(cluster_group, np.int64)
    pairs = index.touching(cluster_group)
    order = np.argsort(cluster_group, kind='stable')
    bounds = np.concatenate([[0], np.cumsum(np.bincount(cluster_group, minlength=count))])
    members = [order[bounds[g]:bounds[g + 1]] for g in range(count)]
    features = np.array([index.features(members[a], members[b]) for a, b in pairs]).reshape(
        len(pairs), len(FEATURES))
    counts, centroids, covariances = index.group_moments(cluster_group, count)
    samples = tuple(index.xyz[index.samples[group].reshape(-1)] for group in members)
    sigma = tuple(np.repeat(index.sigma[group], index.samples.shape[1]) for group in members)
    return PairCandidates(pairs, features, counts, centroids, covariances, samples, sigma)


# --- joining ---------------------------------------------------------------------------------


def join_groups(candidates: PairCandidates, probability: np.ndarray,
                config: PairJoinConfig) -> tuple[np.ndarray, int]:
    """
    Join candidate pairs of probability >= ``join_probability`` while the union stays a plane.

    A join of two components is made only when at least :data:`GUARD_SHARE` of each one's
    sample points lie within ``max_union_sigmas`` σ of the least-squares plane of their
    union, σ that of the sample's own input cluster. Returns ``(new_group (G,), joins)``: the
    component of every input group, numbered by smallest input group, and the number of
    joins made.
    """
    count = len(candidates.counts)
    parent = np.arange(count)
    counts = candidates.counts.astype(np.float64).copy()
    centroids = candidates.centroids.copy()
    covariances = candidates.covariances.copy()
    samples = {k: candidates.samples[k] for k in range(count)}
    band = {k: config.max_union_sigmas * candidates.sample_sigma[k] for k in range(count)}

    def root(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = int(parent[k])
        return k

    def on_plane(k: int, plane: np.ndarray) -> bool:
        residual = np.abs(samples[k] @ plane[:3] + plane[3])
        return bool(len(residual)) and float(np.mean(residual <= band[k])) >= GUARD_SHARE

    chosen = np.flatnonzero(probability >= config.join_probability)
    pairs = candidates.pairs[chosen]
    order = np.lexsort((pairs[:, 1], pairs[:, 0], -probability[chosen]))
    joins = 0
    for a, b in pairs[order]:
        ra, rb = root(int(a)), root(int(b))
        if ra == rb:
            continue
        n, mean, cov = _pooled(counts[ra], centroids[ra], covariances[ra], counts[rb],
                               centroids[rb], covariances[rb])
        plane = planes_from_moments(mean, cov, np.array([n]))[0]
        if not (np.isfinite(plane[3]) and on_plane(ra, plane) and on_plane(rb, plane)):
            continue
        keep, gone = min(ra, rb), max(ra, rb)
        parent[gone] = keep
        counts[keep], centroids[keep], covariances[keep] = n, mean, cov
        samples[keep] = np.concatenate([samples[keep], samples.pop(gone)])
        band[keep] = np.concatenate([band[keep], band.pop(gone)])
        joins += 1
    roots = np.array([root(k) for k in range(count)], np.int64)
    _, new = np.unique(roots, return_inverse=True)
    return new.reshape(-1).astype(np.int64), joins
