"""
MO-RANSAC inference on one cloud: split, DPC, per-cluster RANSAC, merge (Alg. 1 and 2).

Stages, each timed in :attr:`MORansacSegmenter.last_stage_seconds`:

``split``
    K-means (scikit-learn, seeded) on the per-point features divides the cloud into
    ``num_parts`` parts (Sec. III-B, inference).
``network``
    Per part: DPC votes Δx (zero for ``fps-postprocess``), K farthest-point seeds on the
    original points, every point joins the nearest voted seed (eq. 1). With
    ``network_scope='cloud'`` the votes come from one pass over the whole cloud.
``ransac``
    One plane per sub-plane cluster by RANSAC on its original points, all clusters in one
    batch (:func:`~moransac_core.geometry.ransac.ransac_planes_batched`).
``merge``
    Each cluster's inliers are first cut where a seam of the frame's depth image crosses
    them (:func:`~moransac_core.inference.boundaries.split_at_seams`: a sub-plane cluster over two
    touching boxes of one height). Then Algorithm 2 on the pieces, within each part, then
    across parts (:func:`~moransac_core.inference.merge.merge_clusters` with
    ``cluster_part``); a merge its two tests allow is still vetoed where the boundary
    evidence separates the groups
    (:mod:`moransac_core.inference.boundaries`, ``MORansacConfig.boundary``: free space along their
    boundary, a step, adjacency for groups that are no support surface, a faint seam with a
    colour edge). With the learned merge decision (:mod:`moransac_core.inference.pair_join`,
    ``MORansacConfig.pair_join``; with the network only, by default) a pair classifier is asked
    too, and parts the groups it gives less than ``part_probability`` of being one face.
``join``
    The same classifier over every two groups that touch after the merge joins the fragments
    of one face the rules left apart (at least ``join_probability``), while their union stays
    one plane.
``finish``
    Small clusters dropped, outliers reassigned, planes refitted, labels numbered.

Which points end up unassigned (label 0): a cluster's RANSAC outliers do not enter the merge
(its set ``X_k`` is its inliers, so that a sub-cluster straddling an edge is judged by the
surface it mostly lies on), nor do clusters with fewer than three points. After the merge,
groups with fewer than ``min_cluster_points`` points are dropped. With ``reassign_outliers``
every such point then takes the final cluster of its nearest kept neighbour (within
``reassign_radius_m``, one of its 8 nearest) whose plane it lies on; the rest stay 0. The
paper keeps every point in some cluster; here a point is labelled only if it lies on its
cluster's plane, which is what a suction grasp needs. Final planes are least-squares fits
(SVD) of each final cluster, normals facing the camera; labels are numbered by decreasing
size.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np
from scipy.spatial import cKDTree

from moransac_core.errors import ConfigError, MethodUnavailableError
from moransac_core.geometry.cloud import Cloud
from moransac_core.geometry.planes import fit_planes_by_label
from moransac_core.geometry.ransac import is_valid_plane, ransac_planes_batched
from moransac_core.inference.boundaries import BoundaryEvidence, DepthSeams, split_at_seams
from moransac_core.inference.config import MORansacConfig
from moransac_core.inference.merge import merge_clusters
from moransac_core.inference.pair_join import (
    PairFeatures,
    PairModel,
    join_groups,
    load_pair_model,
    pair_candidates,
)
from moransac_core.inference.precision import (
    PrecisionChoice,
    autocast,
    median_seconds,
    resolve_precision,
)
from moransac_core.inference.segmenter import Segmentation

if TYPE_CHECKING:
    from moransac_core.geometry.cloud import DepthImage
    from moransac_core.inference.onnx_network import OnnxNetwork
    from moransac_core.model.network import DPCNet

__all__ = [
    'STAGES',
    'VOTE_NEIGHBOURS',
    'MORansacSegmenter',
    'MergedGroups',
    'assign_part',
    'finish',
    'fit_cluster_planes',
    'split_parts',
]

STAGES = ('split', 'network', 'ransac', 'merge', 'join', 'finish')
"""Keys of :attr:`MORansacSegmenter.last_stage_seconds`, in running order."""

VOTE_NEIGHBOURS = 3
"""Points left out of the network pass take the weighted votes of this many nearest samples."""

_REASSIGN_NEIGHBOURS = 8
"""Kept neighbours an unassigned point may take its cluster from."""

_MEASURE_POINTS = 8192
"""Points of the synthetic part ``moransac bench precision`` times by default."""


# --- split -----------------------------------------------------------------------------------


def split_parts(features: np.ndarray, num_parts: int, fit_points: int, n_init: int,
                seed: int, rng: np.random.Generator) -> np.ndarray:
    """
    Divide points into parts by K-means on their features.

    ``features`` (N, C) float, e.g. ``Cloud.features()``. K-means (``random_state=seed``) is
    fitted on a random sample of at most ``fit_points`` rows drawn from ``rng``, then every
    point joins its nearest centre. Returns (N,) int64 part labels in [0, num_parts); parts
    may be empty when the points have fewer distinct values than ``num_parts``.
    """
    from sklearn.cluster import KMeans
    from threadpoolctl import threadpool_limits

    data = np.asarray(features, dtype=np.float32)
    n = len(data)
    parts = min(num_parts, n)
    if parts <= 1:
        return np.zeros(n, np.int64)
    sample = data if n <= fit_points else data[np.sort(rng.choice(n, fit_points,
                                                                  replace=False))]
    kmeans = KMeans(n_clusters=parts, n_init=n_init, random_state=seed)
    # One thread: on a small busy machine scikit-learn's OpenMP threads wait on each other
    # (here 100 ms with two threads against 5 ms with one, for 8192 x 9 points).
    with threadpool_limits(1, user_api='openmp'), warnings.catch_warnings():
        warnings.simplefilter('ignore')  # "fewer distinct clusters than n_clusters"
        kmeans.fit(sample)
        return cast('np.ndarray', kmeans.predict(data).astype(np.int64))


# --- network and eq. 1 -----------------------------------------------------------------------


_ONNX_SESSIONS: dict[tuple[str, int, int | None], OnnxNetwork] = {}
"""ONNX Runtime sessions by checkpoint (path, modification time) and thread count: a session
runs concurrent calls safely, and the export is the slow part of loading."""


class _Network:
    """A loaded DPC model and how to run it on one point set."""

    def __init__(self, path: Path, config: MORansacConfig, name: str) -> None:
        import torch

        from moransac_core.model import CheckpointError, load_checkpoint
        from moransac_core.model.fold import fold_batch_norm

        if not path.is_file():
            raise MethodUnavailableError(
                f'{name}: no DPC weights at {path} (not shipped yet: train one with '
                '`moransac train` and pass --weights, or save it there); '
                'fps-postprocess needs none')
        device = config.resolved_device()
        self.path = path
        try:
            model, self.dpc, _ = load_checkpoint(path, device)
        except CheckpointError as error:
            raise MethodUnavailableError(f'{name}: cannot use DPC weights: {error}') from error
        # Inference only: BatchNorm folded into the linear layers (model/fold.py).
        self.model = fold_batch_norm(model)
        if self.dpc.use_rgb != config.use_rgb:
            raise ConfigError(
                f'{name}: checkpoint {path} takes {self.dpc.in_channels}-D points, variant '
                f'{config.variant!r} needs {9 if config.use_rgb else 6}-D')
        self.device = torch.device(device)
        self.max_points = config.max_network_points
        self.threads = config.torch_threads
        self.precision = resolve_precision(config.precision, device)
        self.bf16 = self.precision.bf16
        self.onnx = self._onnx(config.runtime, name)
        self.runtime = 'onnxruntime' if self.onnx is not None else 'torch'

    def _onnx(self, runtime: str, name: str) -> OnnxNetwork | None:
        """Return the ONNX Runtime session ``runtime`` asks for, or None for torch (RUNTIMES)."""
        if runtime == 'torch':
            return None
        why = None
        if self.device.type != 'cpu':
            why = f'the network runs on {self.device}'
        elif self.bf16:
            why = 'the network runs bf16 (ONNX Runtime here runs fp32 only)'
        if why is not None and runtime == 'auto':
            return None  # torch's own choice of device and precision, no warning
        session = None
        if why is None:
            session, why = self.onnx_session()
        if why is not None:
            if runtime == 'onnxruntime':
                raise ConfigError(f'{name}: runtime onnxruntime is not possible: {why}')
            warnings.warn(f'{name}: the network runs in torch: {why}', stacklevel=3)
            return None
        return session

    def onnx_session(self) -> tuple[OnnxNetwork | None, str | None]:
        """
        Return the checkpoint's fp32 ONNX Runtime session (or None and why).

        It is exported once per process and does not depend on the precision this network
        runs in (the benchmark times it beside torch's fp32 and bf16).
        """
        from moransac_core.inference.onnx_network import OnnxNetwork, onnxruntime_version

        if onnxruntime_version() is None:
            return None, 'onnxruntime or onnx is not installed (pip install onnxruntime onnx)'
        key = (str(self.path.resolve()), self.path.stat().st_mtime_ns, self.threads)
        if key not in _ONNX_SESSIONS:
            try:  # one export per checkpoint and process (about 1 s)
                _ONNX_SESSIONS[key] = OnnxNetwork(cast('DPCNet', self.model), self.dpc,
                                                  self.threads)
            except Exception as error:  # any exporter or session failure: torch runs it
                return None, f'the export failed: {type(error).__name__}: {error}'.splitlines()[0]
        return _ONNX_SESSIONS[key], None

    def measure(self, points: int = _MEASURE_POINTS,
                repeats: int = 3) -> dict[str, float | None]:
        """
        Median seconds of one pass over a synthetic part of ``points`` points, by path.

        Keys ``fp32`` and ``bf16`` (torch) and ``onnxruntime`` (fp32; None where ONNX Runtime
        cannot run it), timed alternately
        (:func:`~moransac_core.inference.precision.median_seconds`).
        """
        import torch

        from moransac_core.model import prepare_input

        rng = np.random.default_rng(0)
        n = max(self.dpc.min_points, points)
        xyz = np.column_stack([rng.uniform(-0.3, 0.3, (n, 2)), rng.uniform(0.6, 0.9, n)])
        extra = [rng.uniform(0, 1, (n, 3))] if self.dpc.use_rgb else []
        features = np.concatenate([xyz, *extra, np.tile([0.0, 0.0, -1.0], (n, 1))], axis=1)
        network_input, hierarchy = prepare_input(features, self.dpc)
        on_device = network_input.to(self.device), hierarchy.to(self.device)

        def torch_pass(bf16: bool) -> Callable[[], None]:
            def run() -> None:
                with self._threads(), torch.inference_mode(), autocast(self.device.type,
                                                                        bf16):
                    self.model(*on_device)
            return run

        runs: dict[str, Callable[[], object]] = {'fp32': torch_pass(False),
                                                 'bf16': torch_pass(True)}
        session = self.onnx_session()[0] if self.device.type == 'cpu' else None
        if session is not None:
            runs['onnxruntime'] = lambda: session(network_input, hierarchy)
        times: dict[str, float | None] = {'onnxruntime': None}
        times.update(median_seconds(runs, repeats))
        return times

    @contextmanager
    def _threads(self) -> Iterator[None]:
        """Run with ``torch_threads`` intra-op threads, then restore torch's setting."""
        import torch

        threads = torch.get_num_threads()
        if self.threads is not None:
            torch.set_num_threads(self.threads)
        try:
            yield
        finally:
            torch.set_num_threads(threads)

    def votes(self, features: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """
        Votes (n, 3) in network units of the rows of ``features`` (n, C), metres in.

        Sampled down to ``max_network_points`` (the rest take the inverse-distance mean of
        their 3 nearest samples' votes)
        or padded up to ``DPCConfig.min_points`` by repeating random rows.
        """
        import torch

        from moransac_core.model import prepare_input

        n = len(features)
        index = np.arange(n)
        if self.max_points is not None and n > self.max_points:
            index = np.sort(rng.choice(n, self.max_points, replace=False))
        m = len(index)
        if m < self.dpc.min_points:
            index = np.concatenate([index, index[rng.integers(0, m, self.dpc.min_points - m)]])
        network_input, hierarchy = prepare_input(features[index], self.dpc)
        if self.onnx is not None:
            votes = self.onnx(network_input, hierarchy)[0, :m].astype(np.float64)
        else:
            with self._threads(), torch.inference_mode(), autocast(self.device.type,
                                                                    self.bf16):
                out = self.model(network_input.to(self.device), hierarchy.to(self.device))
            votes = out[0, :m].float().cpu().numpy().astype(np.float64)
        if m == n:
            return votes
        # The others: the inverse-distance mean of their 3 nearest samples' votes (as
        # PointNet++ interpolates features), not one neighbour's, which may lie across an edge.
        # (Only the others are looked up: the samples keep their own.)
        others = np.ones(n, bool)
        others[index[:m]] = False
        rest = np.flatnonzero(others)
        distance, nearest = cKDTree(features[index[:m], :3]).query(
            features[rest, :3], k=min(VOTE_NEIGHBOURS, m), workers=-1)
        distance, nearest = distance.reshape(len(rest), -1), nearest.reshape(len(rest), -1)
        weight = 1.0 / np.maximum(distance, 1e-6)
        weight /= weight.sum(axis=1, keepdims=True)
        out = np.empty((n, votes.shape[1]))
        out[index[:m]] = votes
        out[rest] = np.einsum('nk,nkc->nc', weight, votes[nearest])
        return out


def assign_part(xyz_m: np.ndarray, votes: np.ndarray | None, seeds: int,
                unit_m: float) -> np.ndarray:
    """Eq. 1 for one part: FPS seeds on ``xyz_m`` (n, 3), nearest voted seed; (n,) labels."""
    from moransac_core.model import assign_clusters

    centred = (xyz_m - xyz_m.mean(axis=0)) / unit_m
    offsets = np.zeros_like(centred) if votes is None else votes
    labels, _ = assign_clusters(centred, offsets, min(seeds, len(xyz_m)))
    return labels


# --- per-cluster RANSAC ----------------------------------------------------------------------


def fit_cluster_planes(xyz: np.ndarray, labels: np.ndarray, num_clusters: int,
                       threshold_m: float, iterations: int, max_points: int,
                       rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """
    RANSAC one plane per cluster, all clusters in one batch.

    ``xyz`` (N, 3) metres, ``labels`` (N,) in [0, num_clusters). Hypotheses of cluster k are
    scored on at most ``max_points`` random points of it. Returns planes (K, 4) (normals
    facing the origin; :data:`INVALID_PLANE` for clusters of fewer than three points) and the
    (N,) mask of points closer than ``threshold_m`` to their cluster's plane.
    """
    points = np.asarray(xyz, dtype=np.float64)
    labels = np.asarray(labels, np.int64)
    if num_clusters == 0:
        return np.zeros((0, 4)), np.zeros(len(points), bool)
    # Random order within each cluster: the first max_points of it form its scoring sample.
    order = np.lexsort((rng.random(len(points)), labels))
    sizes = np.bincount(labels, minlength=num_clusters)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    rank = np.arange(len(points)) - starts[labels[order]]
    lengths = np.minimum(sizes, max_points)
    keep = rank < max_points
    batch = np.zeros((num_clusters, max(int(lengths.max()), 3), 3))
    batch[labels[order][keep], rank[keep]] = points[order][keep]
    planes, _ = ransac_planes_batched(batch, lengths, threshold_m, iterations, rng)
    residual = np.abs(np.einsum('ni,ni->n', points, planes[labels, :3]) + planes[labels, 3])
    return planes, residual < threshold_m


# --- finish ----------------------------------------------------------------------------------


def _reassign(xyz: np.ndarray, labels: np.ndarray, planes: np.ndarray, radius_m: float,
              threshold_m: float) -> np.ndarray:
    """Give unassigned points (-1) the label of a near kept neighbour whose plane fits."""
    kept = np.flatnonzero(labels >= 0)
    loose = np.flatnonzero(labels < 0)
    if not len(kept) or not len(loose):
        return labels
    k = min(_REASSIGN_NEIGHBOURS, len(kept))
    dist, near = cKDTree(xyz[kept]).query(xyz[loose], k=k, distance_upper_bound=radius_m,
                                          workers=-1)
    dist, near = dist.reshape(len(loose), k), near.reshape(len(loose), k)
    found = np.isfinite(dist)
    candidate = np.where(found, labels[kept[np.minimum(near, len(kept) - 1)]], 0)
    plane = planes[candidate]  # (n, k, 4)
    residual = np.abs(np.einsum('ni,nki->nk', xyz[loose], plane[..., :3]) + plane[..., 3])
    fits = found & (residual < threshold_m)
    first = np.argmax(fits, axis=1)
    take = fits[np.arange(len(loose)), first]
    out = labels.copy()
    out[loose[take]] = candidate[take, first[take]]
    return out


def finish(xyz: np.ndarray, groups: np.ndarray, count: int, config: MORansacConfig) -> (
        Segmentation):
    """
    Make the final labels from merged groups (N,) in [-1, count).

    Drop small groups, reassign loose points, refit planes, number by size.

    See the module docstring. Returns labels 1..M by decreasing size (0: unassigned) and
    their least-squares planes.
    """
    points = np.asarray(xyz, dtype=np.float64)
    labels = np.asarray(groups, np.int64).copy()
    sizes = np.bincount(labels[labels >= 0], minlength=count)
    labels[(labels >= 0) & (sizes[np.maximum(labels, 0)] < config.min_cluster_points)] = -1
    planes = fit_planes_by_label(points, labels, count)
    labels[(labels >= 0) & ~is_valid_plane(planes)[np.maximum(labels, 0)]] = -1
    if config.reassign_outliers:
        labels = _reassign(points, labels, planes, config.reassign_radius_m,
                           config.ransac_threshold_m)
        planes = fit_planes_by_label(points, labels, count)
    sizes = np.bincount(labels[labels >= 0], minlength=count)
    used = np.flatnonzero(sizes)
    used = used[np.argsort(-sizes[used], kind='stable')]
    lookup = np.zeros(count + 1, np.int32)
    lookup[used] = np.arange(1, len(used) + 1, dtype=np.int32)
    out = lookup[np.where(labels >= 0, labels, count)]
    return Segmentation(out, planes[used].reshape(-1, 4))


# --- the segmenter ---------------------------------------------------------------------------


@dataclass(frozen=True)
class MergedGroups:
    """
    The merge's groups of one cloud, before the learned join and the finish.

    Attributes
    ----------
    groups : (N,) int64 group of every point in [-1, count) (-1: a RANSAC outlier).
    count : The number of groups.
    cluster_group : (K,) the group of every input cluster of the merge.
    features : The pair features of the merge's input clusters, when the learned parts (or
        ``merge_groups(record=True)``) asked for them.
    queries : With ``record=True``, the ``(clusters_a, clusters_b)`` of every merge Algorithm 2
        and the boundary rules allowed, as the learned part was asked about it.

    """

    groups: np.ndarray
    count: int
    cluster_group: np.ndarray
    features: PairFeatures | None = None
    queries: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)


@dataclass(frozen=True)
class _Clusters:
    """Sub-plane clusters of a cloud: (N,) labels in [0, K) and the (K,) part of each."""

    labels: np.ndarray
    part: np.ndarray


class MORansacSegmenter:
    """
    MO-RANSAC (or its ``fps-postprocess`` ablation) behind the PlaneSegmenter interface.

    The DPC checkpoint is loaded once, here; ``segment`` is deterministic for a fixed config
    and seed (every call draws from its own ``numpy.random.default_rng(seed)``, K-means uses
    ``random_state=seed``). Raises :class:`~moransac_core.errors.MethodUnavailableError` with
    a one-line message when the checkpoint (or, with the learned merge decision on, the pair
    classifier) is missing or unreadable, and :class:`~moransac_core.errors.ConfigError` when
    it does not take the variant's input.

    Attributes
    ----------
    name : Method name (``config.method``: :data:`~.config.METHOD_VARIANTS`).
    config : The configuration.
    seed : Seed of every random choice.
    last_stage_seconds : Wall time of each stage (:data:`STAGES`) of the last ``segment``.

    """

    def __init__(self, config: MORansacConfig | None = None, seed: int = 0) -> None:
        self.config = config if config is not None else MORansacConfig()
        if not isinstance(self.config, MORansacConfig):
            raise ConfigError(f'config must be a MORansacConfig, got '
                              f'{type(self.config).__name__}')
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError(f'seed must be a non-negative int, got {seed!r}')
        self.seed = seed
        self.name = self.config.method
        # Import the heavy modules now rather than in the first segment() call.
        import sklearn.cluster  # noqa: F401

        import moransac_core.model  # noqa: F401

        path = self.config.resolved_weights_path()
        self._network = None if path is None else _Network(path, self.config, self.name)
        # The pair classifier of the learned merge, loaded once (a missing one is refused
        # now, not at the first frame); None where the learned merge is off.
        self._pair_model: PairModel | None = None
        join = self.config.pair_join
        if join.active(self.config.uses_network):
            try:
                self._pair_model = load_pair_model(join.resolved_model_path())
            except ConfigError as error:
                raise MethodUnavailableError(f'{self.name}: {error}') from error
        self.last_stage_seconds: dict[str, float] = {}

    @property
    def precision(self) -> PrecisionChoice | None:
        """The precision the network runs in and why (None without a network)."""
        return self._network.precision if self._network is not None else None

    @property
    def runtime(self) -> str | None:
        """What runs the network's forward pass (``torch``, ``onnxruntime``; None without)."""
        return self._network.runtime if self._network is not None else None

    def forward_seconds(self, points: int,
                        repeats: int = 3) -> tuple[int, dict[str, float | None]]:
        """
        Median seconds of one network pass over ``points`` points, by path.

        Torch fp32 and bf16, and ONNX Runtime fp32 (None where it cannot run), over a synthetic
        part, the hierarchy built once outside the timing. Returns the points actually fed (at
        least the network's ``min_points``) and the times. Raises ConfigError for
        ``fps-postprocess``.
        """
        if self._network is None:
            raise ConfigError(f'{self.name} has no network to time')
        fed = max(points, self._network.dpc.min_points)
        return fed, self._network.measure(fed, repeats)

    @property
    def unit_m(self) -> float:
        """Metres per network unit (that of the checkpoint; 0.1 without one)."""
        return self._network.dpc.coord_unit_m if self._network is not None else 0.1

    def _clusters(self, cloud: Cloud, part: np.ndarray, rng: np.random.Generator,
                  features: np.ndarray) -> _Clusters:
        cfg = self.config
        xyz = np.asarray(cloud.xyz, dtype=np.float64)
        labels = np.zeros(len(xyz), np.int64)
        cluster_part: list[np.ndarray] = []
        whole = None
        if self._network is not None and cfg.network_scope == 'cloud':
            whole = self._network.votes(features, rng)
        offset = 0
        for value in range(int(part.max(initial=-1)) + 1):
            index = np.flatnonzero(part == value)
            if not len(index):
                continue
            if whole is not None:
                votes = whole[index]
            elif self._network is not None:
                votes = self._network.votes(features[index], rng)
            else:
                votes = None
            local = assign_part(xyz[index], votes, cfg.seeds_per_part, self.unit_m)
            count = int(local.max()) + 1
            labels[index] = local + offset
            cluster_part.append(np.full(count, value, np.int64))
            offset += count
        part_of = np.concatenate(cluster_part) if cluster_part else np.zeros(0, np.int64)
        return _Clusters(labels, part_of)

    def segment(self, cloud: Cloud) -> Segmentation:
        """Return plane instances of ``cloud`` (labels 0 = unassigned, see the module doc)."""
        xyz = np.asarray(cloud.xyz, dtype=np.float64)
        if len(xyz) < 3:
            self.last_stage_seconds = dict.fromkeys(STAGES, 0.0)
            return Segmentation(np.zeros(len(xyz), np.int32), np.zeros((0, 4)))
        merged = self.merge_groups(cloud)
        stages = self.last_stage_seconds
        clock = time.perf_counter()
        groups, count = merged.groups, merged.count
        model = self._pair_model
        if model is not None and merged.features is not None:
            candidates = pair_candidates(merged.features, merged.cluster_group, count)
            new, _ = join_groups(candidates, model.probability(candidates.features),
                                 self.config.pair_join)
            groups = np.where(groups >= 0, new[np.maximum(groups, 0)], -1)
            count = int(new.max(initial=-1)) + 1
        now = time.perf_counter()
        stages['join'] = now - clock
        segmentation = finish(xyz, groups, count, self.config)
        stages['finish'] = time.perf_counter() - now
        return segmentation

    def merge_groups(self, cloud: Cloud, record: bool = False) -> MergedGroups:
        """
        Run every stage up to the merge (split, network, RANSAC, seams, Algorithm 2).

        Sets :attr:`last_stage_seconds` (the later stages 0). With ``record`` the pair
        features are built whatever the configuration, and every merge the rules allowed is
        kept in ``queries`` (the training data of the learned part).
        """
        cfg = self.config
        stages = dict.fromkeys(STAGES, 0.0)
        self.last_stage_seconds = stages
        xyz = np.asarray(cloud.xyz, dtype=np.float64)
        rng = np.random.default_rng(self.seed)
        clock = time.perf_counter()

        def lap(stage: str) -> None:
            nonlocal clock
            now = time.perf_counter()
            stages[stage] = now - clock
            clock = now

        features = cloud.features(cfg.use_rgb)
        part = split_parts(features, cfg.num_parts, cfg.kmeans_fit_points, cfg.kmeans_n_init,
                           self.seed, rng)
        lap('split')
        clusters = self._clusters(cloud, part, rng, features)
        lap('network')
        planes, inliers = fit_cluster_planes(
            xyz, clusters.labels, len(clusters.part), cfg.ransac_threshold_m,
            cfg.ransac_iterations, cfg.ransac_max_points, rng)
        lap('ransac')
        members = np.where(inliers, clusters.labels, -1)
        cluster_part = clusters.part
        source = cloud.source
        seams = None
        if source is not None and (cfg.boundary.seam_split or cfg.boundary.free_space):
            seams = DepthSeams(source.depth_m, source.K, cfg.boundary)
        if cfg.boundary.seam_split and seams is not None:
            depth = cast('DepthImage', source)  # not None: seams were built from it
            pieces = split_at_seams(xyz, cloud.pixel_index, members, planes, depth.depth_m,
                                    depth.K, cfg.boundary, seams)
            members, planes = pieces.labels, pieces.planes
            cluster_part = cluster_part[pieces.parent]
        learned = self._pair_model is not None
        evidence = None
        if cfg.boundary.enabled or ((learned or record) and cfg.boundary.free_space):
            evidence = BoundaryEvidence(
                xyz, cloud.rgb, cloud.pixel_index, members, planes,
                None if source is None else source.depth_m,
                None if source is None else source.K, cfg.boundary, seams)
        index = None
        if learned or record:
            focal = float(source.K[0, 0]) if source is not None else 615.0
            index = PairFeatures(xyz, cloud.rgb, cloud.normals, members, planes, focal,
                                 float(cloud.image_shape[0] * cloud.image_shape[1]),
                                 cfg.pair_join, evidence, cfg.boundary.noise)
        queries: list[tuple[np.ndarray, np.ndarray]] = []
        veto = self._veto(evidence, index if learned else None, queries if record else None)
        merged = merge_clusters(xyz, members, planes, cfg.merge, cluster_part=cluster_part,
                                veto=veto)
        lap('merge')
        return MergedGroups(merged.relabel(members), merged.num_groups, merged.group, index,
                            queries)

    def _veto(self, evidence: BoundaryEvidence | None, index: PairFeatures | None,
              queries: list[tuple[np.ndarray, np.ndarray]] | None
              ) -> Callable[[np.ndarray, np.ndarray], bool] | None:
        """Build the merge's veto: the boundary rules, then the learned part (when it parts)."""
        keep_rules = self.config.boundary.enabled and self.config.pair_join.rules
        rules = evidence.separated if evidence is not None and keep_rules else None
        part = self.config.pair_join.part_probability
        model = self._pair_model if index is not None and part > 0 else None
        if model is None and queries is None:
            return rules

        def veto(a: np.ndarray, b: np.ndarray) -> bool:
            if rules is not None and rules(a, b):
                return True
            if queries is not None:
                queries.append((a.copy(), b.copy()))
            if model is None:
                return False
            x = cast('PairFeatures', index).features(a, b)
            return bool(model.probability(x[None])[0] < part)

        return veto

