"""
Every parameter of MO-RANSAC inference, in one frozen dataclass.

Lengths are metres (``_m``), in the camera frame; the network's own units never appear here
(:mod:`moransac_core.model.config`). The defaults suit 32768-point tabletop clouds from a
depth camera 0.5-1.5 m away (points about 5 mm apart, noise about 2 mm).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from moransac_core.config_checks import fail, is_int, is_number
from moransac_core.inference.boundaries import BoundaryConfig
from moransac_core.inference.merge import MergeConfig
from moransac_core.inference.pair_join import PairJoinConfig
from moransac_core.inference.precision import PRECISIONS

__all__ = [
    'DEFAULT_WEIGHTS',
    'DEVICES',
    'METHOD_VARIANTS',
    'NETWORK_SCOPES',
    'RUNTIMES',
    'VARIANTS',
    'WEIGHTS_DIR',
    'MORansacConfig',
]

METHOD_VARIANTS = {'mo-ransac': 'rgbd', 'mo-ransac-depth': 'depth',
                   'fps-postprocess': 'fps-postprocess'}
"""The learned methods by name (:data:`moransac_core.inference.methods.LEARNED_METHODS`) and the
variant of :class:`MORansacConfig` each runs: the one table of the two names."""

VARIANTS = tuple(METHOD_VARIANTS.values())
"""``rgbd``: DPC on 9-D points (xyz, rgb, normal), the paper's MO-RANSAC (RGB + Depth).
``depth``: DPC on 6-D points (xyz, normal), MO-RANSAC (Depth). ``fps-postprocess``: the
paper's ablation "FPS + PostProcess", no network: every point joins its nearest FPS seed on
the original points (no votes), then the same planes and merge; it needs no weights."""

NETWORK_SCOPES = ('parts', 'cloud')
"""``parts``: the paper's inference, each K-means part is fed to DPC on its own. ``cloud``:
one DPC pass over the whole cloud (one third of the network cost), the parts then only
decide where the seeds go and which clusters the first merge stage compares."""

RUNTIMES = ('auto', 'torch', 'onnxruntime')
"""What runs the network's forward pass. ``torch``: the model itself. ``onnxruntime``: ONNX
Runtime on the CPU, from the model exported at load (fp32 only;
:mod:`~moransac_core.inference.onnx_network`). ``auto``: ONNX Runtime where the network runs
fp32 on the CPU and onnxruntime is installed, torch otherwise (a CUDA device, bf16)."""

DEVICES = ('auto', 'cpu', 'cuda')
"""Device names besides torch's own (``cuda:1``, ...): ``auto`` is ``cuda`` where torch sees
a CUDA device, else ``cpu``."""

WEIGHTS_DIR = Path(__file__).resolve().parents[1] / 'weights'
"""Where the shipped DPC checkpoints live (``moransac_core/weights``)."""

DEFAULT_WEIGHTS = {'rgbd': 'dpc_rgbd.pt', 'depth': 'dpc_depth.pt'}
"""Checkpoint file name per variant, inside :data:`WEIGHTS_DIR`."""


@dataclass(frozen=True)
class MORansacConfig:
    """
    MO-RANSAC inference: split, DPC, per-cluster RANSAC, merge.

    Attributes
    ----------
    variant : One of :data:`VARIANTS`.
    num_parts : The cloud is split into this many parts by K-means on the per-point
        features (9-D ``[xyz, rgb, normal]``, or 6-D ``[xyz, normal]`` for ``depth``), as
        the paper's inference does with 3.
    kmeans_fit_points : K-means is fitted on a random sample of at most this many points;
        every point then joins its nearest centre.
    kmeans_n_init : K-means restarts (scikit-learn's ``n_init``), seeded by the segmenter.
    seeds_per_part : K, the farthest-point seeds (sub-plane clusters) per part.
    max_network_points : A point set fed to the network (a part, or the cloud with
        ``network_scope='cloud'``) with more points is sampled down to this many; the
        others take the inverse-distance mean of their 3 nearest samples' votes. None: no
        limit. A set with fewer points than the network needs (``DPCConfig.min_points``) is
        padded by repeating random points, as ``sample_cloud(pad=True)`` does. 16384: the
        shipped RGB-D network's pass takes 45 ms fp32 on two cores there (64 ms on the whole
        32768-point cloud), inside the 60 ms the speed issue allows it.
    network_scope : One of :data:`NETWORK_SCOPES`. ``cloud``, the regime the shipped RGB-D
        weights were trained in (``config/train/synthetic_cpu_teacher.yaml``): one pass
        over the cloud, then the paper's K-means parts for the seeds and the first merge
        stage. ``parts`` is the paper's inference.
    ransac_threshold_m : Inlier distance of the plane RANSAC run on every cluster; a
        cluster's set ``X_k`` for the merge is its inliers.
    ransac_iterations : Three-point hypotheses per cluster.
    ransac_max_points : Hypotheses are scored on at most this many random points of a
        cluster; the inliers are then all its points near the plane found.
    merge : β, γ, δ and U of Algorithm 2 (:class:`~moransac_core.inference.merge.MergeConfig`).
    boundary : The boundary tests that may veto a merge: free space on the frame's depth
        between the groups, and (opt-in) a colour difference between small groups
        (:class:`~moransac_core.inference.boundaries.BoundaryConfig`).
    pair_join : The learned merge decision, which parts groups in the merge and joins touching
        ones after it (:class:`~moransac_core.inference.pair_join.PairJoinConfig`; by default
        with the network only).
    min_cluster_points : Merged clusters with fewer points are dropped (label 0).
    reassign_outliers : Points in no kept cluster (RANSAC outliers, dropped clusters) take
        the cluster of their nearest kept neighbour within ``reassign_radius_m`` whose
        plane they lie on (closer than ``ransac_threshold_m``); the others stay label 0.
    reassign_radius_m : See ``reassign_outliers``.
    weights_path : DPC checkpoint; None: ``moransac_core/weights/dpc_rgbd.pt`` or
        ``dpc_depth.pt`` (:data:`DEFAULT_WEIGHTS`). Unused by ``fps-postprocess``.
    device : Torch device of the network (``auto``: ``cuda`` where torch sees one, else
        ``cpu``; :data:`DEVICES`).
    runtime : What runs the forward pass, one of :data:`RUNTIMES` (``auto``: ONNX Runtime
        for fp32 on the CPU where it is installed, else torch).
    precision : The network's compute precision, one of ``auto``, ``fp32``, ``bf16``
        (:data:`~moransac_core.inference.precision.PRECISIONS`); ``auto``: bf16 only where the
        CPU has AMX-BF16, fp32 otherwise (AVX512_BF16 alone included), decided by the CPU
        and never by a timing, so every run on one machine gives the same labels (votes
        come back float32 either way).
    bf16 : Deprecated, use ``precision``: True is ``bf16``, False ``fp32``, None (the
        default) leaves ``precision`` in charge.
    torch_threads : Intra-op threads of the network's forward pass (set around it, then
        restored); None: torch's default. On a small machine shared with other busy
        processes 1 can be several times faster than 2 (OpenMP threads that wait for each
        other at every layer).

    """

    variant: str = 'rgbd'
    num_parts: int = 3
    kmeans_fit_points: int = 8192
    kmeans_n_init: int = 1
    seeds_per_part: int = 64
    max_network_points: int | None = 16384
    network_scope: str = 'cloud'
    ransac_threshold_m: float = 0.008
    ransac_iterations: int = 50
    ransac_max_points: int = 128
    merge: MergeConfig = field(default_factory=MergeConfig)
    boundary: BoundaryConfig = field(default_factory=BoundaryConfig)
    pair_join: PairJoinConfig = field(default_factory=PairJoinConfig)
    min_cluster_points: int = 50
    reassign_outliers: bool = True
    reassign_radius_m: float = 0.02
    weights_path: str | Path | None = None
    device: str = 'auto'
    runtime: str = 'auto'
    precision: str = 'auto'
    bf16: bool | None = None
    torch_threads: int | None = None

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            fail(self, 'variant', f'one of {VARIANTS}')
        if self.network_scope not in NETWORK_SCOPES:
            fail(self, 'network_scope', f'one of {NETWORK_SCOPES}')
        for name, low in (('num_parts', 1), ('kmeans_fit_points', 1), ('kmeans_n_init', 1),
                          ('seeds_per_part', 1), ('ransac_iterations', 1),
                          ('ransac_max_points', 3), ('min_cluster_points', 1)):
            if not (is_int(getattr(self, name)) and getattr(self, name) >= low):
                fail(self, name, f'an int >= {low}')
        if self.kmeans_fit_points < self.num_parts:
            fail(self, 'kmeans_fit_points', f'>= num_parts ({self.num_parts})')
        if self.torch_threads is not None and not (
                is_int(self.torch_threads) and self.torch_threads >= 1):
            fail(self, 'torch_threads', 'None or an int >= 1')
        if self.max_network_points is not None and not (
                is_int(self.max_network_points) and self.max_network_points >= 1):
            fail(self, 'max_network_points', 'None or an int >= 1')
        for name in ('ransac_threshold_m', 'reassign_radius_m'):
            if not (is_number(getattr(self, name)) and getattr(self, name) > 0):
                fail(self, name, 'a finite number > 0')
        if not isinstance(self.merge, MergeConfig):
            fail(self, 'merge', 'a MergeConfig')
        if not isinstance(self.boundary, BoundaryConfig):
            fail(self, 'boundary', 'a BoundaryConfig')
        if not isinstance(self.pair_join, PairJoinConfig):
            fail(self, 'pair_join', 'a PairJoinConfig')
        if not isinstance(self.reassign_outliers, bool):
            fail(self, 'reassign_outliers', 'a bool')
        if self.precision not in PRECISIONS:
            fail(self, 'precision', f'one of {PRECISIONS}')
        if self.bf16 is not None:
            if not isinstance(self.bf16, bool):
                fail(self, 'bf16', 'None or a bool (deprecated: use precision)')
            legacy = 'bf16' if self.bf16 else 'fp32'
            if self.precision not in ('auto', legacy):
                fail(self, 'bf16', f'None, or agreeing with precision={self.precision!r}')
            object.__setattr__(self, 'precision', legacy)
        if self.weights_path is not None and not isinstance(self.weights_path, (str, Path)):
            fail(self, 'weights_path', 'None or a path')
        if not (isinstance(self.device, str) and self.device):
            fail(self, 'device', 'a torch device name')
        if self.runtime not in RUNTIMES:
            fail(self, 'runtime', f'one of {RUNTIMES}')

    def resolved_device(self) -> str:
        """``device``, with ``auto`` made ``cuda`` or ``cpu`` by what torch sees now."""
        if self.device != 'auto':
            return self.device
        import torch

        return 'cuda' if torch.cuda.is_available() else 'cpu'

    @property
    def method(self) -> str:
        """The method name of this variant (:data:`METHOD_VARIANTS`)."""
        return next(name for name, variant in METHOD_VARIANTS.items()
                    if variant == self.variant)

    @property
    def uses_network(self) -> bool:
        """Whether the variant runs DPC (all but ``fps-postprocess``)."""
        return self.variant != 'fps-postprocess'

    @property
    def use_rgb(self) -> bool:
        """Whether colour is part of the features (K-means and network): not for ``depth``."""
        return self.variant != 'depth'

    def resolved_weights_path(self) -> Path | None:
        """Return the checkpoint to load: ``weights_path``, the default, or None without DPC."""
        if not self.uses_network:
            return None
        if self.weights_path is not None:
            return Path(self.weights_path)
        return WEIGHTS_DIR / DEFAULT_WEIGHTS[self.variant]
