"""
Validation during training: the loss and raw-DPC-cluster metrics on held-out synthetic frames.

The frames are frame ``i`` of series ``validation.seed_start + i`` (seeds 900..999, never used
for training or evaluation, see :mod:`.config`). Each is prepared once, without augmentation,
and scored after every ``validation.every_steps`` steps:

* ``val_loss``: the contrastive loss with fixed seeds and RANSAC generators per frame, so it
  changes only with the weights;
* ``val_voi``, ``val_ri``, ``val_sc``: the raw DPC clustering (eq. 1 with K =
  ``validation.k`` FPS seeds, no per-cluster RANSAC, no merge: the full MO-RANSAC inference
  lives in :mod:`moransac_core.inference`), mapped to the image through each pixel's nearest
  sampled point and scored by :func:`~moransac_core.metrics.evaluate_labels` (0.5 cm voxels).
  Raw clusters over-segment, so these numbers sit well below the pipeline's; they are for
  comparing checkpoints;
* ``val_purity``: the share of labelled pixels whose raw cluster's most common plane label
  is their own (1: no cluster straddles two planes). This is what DPC is for: the merge can
  join pure sub-clusters, it cannot split mixed ones.

:func:`baseline_metrics` gives the same with zero votes (FPS + nearest seed on x, the
paper's ablation) as the reference a trained network should beat.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from moransac_core.geometry.cloud import backproject, labels_to_image, valid_depth_mask
from moransac_core.io.frames import Frame
from moransac_core.metrics import evaluate_labels
from moransac_core.model.network import DPCNet, assign_clusters
from moransac_core.precision import autocast, resolve_precision
from moransac_core.training.config import TrainConfig
from moransac_core.training.data import Sample, prepare_sample
from moransac_core.training.losses import contrastive_loss

METRICS = ('val_loss', 'val_inlier_fraction', 'val_voi', 'val_ri', 'val_sc', 'val_purity')
"""Keys of :func:`validate`'s result, in CSV column order."""


@dataclass(frozen=True)
class ValidationFrame:
    """
    One prepared validation frame.

    Attributes
    ----------
    sample : The network input (no augmentation) and its loss seeds.
    xyz_m : (length, 3) float32 camera-frame metres of the valid sampled points.
    frame : The frame with its plane labels (only ``labels``, ``depth_m`` and ``K`` are kept).
    full_xyz_m : (M, 3) float32 camera-frame points of every valid pixel.
    full_pixel_index : (M,) int64 their flat pixel indices.
    loss_seed : Seed of the frame's RANSAC generator.

    """

    sample: Sample
    xyz_m: np.ndarray
    frame: Frame
    full_xyz_m: np.ndarray
    full_pixel_index: np.ndarray
    loss_seed: tuple[int, int]


def build_validation_set(config: TrainConfig) -> list[ValidationFrame]:
    """Generate and prepare the validation frames of ``config.validation``."""
    from dataclasses import replace

    from moransac_core.synthetic import frame_name, generate_frame

    val = config.validation
    data = config.data
    if val.num_points is not None:
        data = replace(data, num_points=val.num_points)
    synthetic = _synthetic(config)
    frames = []
    for i in range(val.num_frames):
        seed = val.seed_start + i
        frame = generate_frame(seed, i, synthetic)
        rng = np.random.default_rng([seed, i, 1])
        sample = prepare_sample(frame, rng, data, None, (config.loss.k_min, config.loss.k_max),
                                config.model, sample=-1, name=frame_name(seed, i),
                                keep_cloud=True)
        xyz_m = sample.cloud.xyz[:sample.length]
        sample = replace(sample, cloud=None)
        pixels = np.flatnonzero(valid_depth_mask(frame.depth_m).reshape(-1))
        kept = Frame(frame.rgb[:1, :1], frame.depth_m, frame.K, labels=frame.labels,
                     name=frame.name)
        frames.append(ValidationFrame(sample, xyz_m, kept, backproject(frame.depth_m, frame.K,
                                                                         pixels),
                                      pixels.astype(np.int64), (seed, i)))
    return frames


def _synthetic(config: TrainConfig) -> object:
    from moransac_core.training.config import _synthetic_config

    return _synthetic_config(config.validation.synthetic, 'validation.synthetic')


def _score(frame: ValidationFrame, labels: np.ndarray) -> dict[str, float]:
    image = labels_to_image(frame.xyz_m, labels + 1, frame.full_xyz_m, frame.full_pixel_index,
                            frame.frame.shape)
    scores = evaluate_labels(image, frame.frame.labels, frame.frame.depth_m, frame.frame.K)
    return {**scores, 'purity': cluster_purity(image, frame.frame.labels)}


def cluster_purity(clusters: np.ndarray, planes: np.ndarray) -> float:
    """
    Share of pixels whose cluster's most common plane label is their own.

    ``clusters`` and ``planes`` are (H, W) integer images; pixels where ``clusters`` is 0 or
    ``planes`` is -1 are left out (NaN when none is left).
    """
    keep = (clusters.reshape(-1) > 0) & (planes.reshape(-1) != -1)
    if not keep.any():
        return float('nan')
    _, pair = np.unique(np.stack([clusters.reshape(-1)[keep], planes.reshape(-1)[keep]]),
                        axis=1, return_inverse=True)
    cluster_of_pair = np.zeros(pair.max() + 1, np.int64)
    cluster_of_pair[pair] = clusters.reshape(-1)[keep]
    counts = np.bincount(pair)
    best = np.zeros(cluster_of_pair.max() + 1, np.int64)
    np.maximum.at(best, cluster_of_pair, counts)
    return float(best.sum() / keep.sum())


def _mean(rows: list[dict[str, float]]) -> dict[str, float]:
    return {key: float(np.mean([row[key] for row in rows])) for key in rows[0]}


@torch.no_grad()
def validate(model: DPCNet, frames: list[ValidationFrame], config: TrainConfig,
             device: torch.device, bf16: bool | None = None) -> dict[str, float]:
    """
    Score ``model`` on the validation frames; returns the means of :data:`METRICS`.

    The forward passes run under bfloat16 autocast if ``bf16`` (None: as
    ``config.precision`` resolves on ``device``, :func:`~moransac_core.precision
    .resolve_precision`). The model is put in eval mode (BatchNorm running statistics) and
    back in its previous mode afterwards.
    """
    if bf16 is None:
        bf16 = resolve_precision(config.precision, str(device), cache_key='train').bf16
    was_training = model.training
    model.eval()
    rows = []
    try:
        for frame in frames:
            sample = frame.sample
            features = sample.features.to(device)
            with autocast(device.type, bf16):
                votes = model(features, sample.hierarchy.to(device))
            rows.append(_frame_metrics(frame, votes.float().cpu(), config))
    finally:
        model.train(was_training)
    return _mean(rows)


def baseline_metrics(frames: list[ValidationFrame], config: TrainConfig) -> dict[str, float]:
    """:func:`validate` with zero votes: FPS seeds and nearest seed on x (no network)."""
    return _mean([_frame_metrics(frame, torch.zeros_like(frame.sample.features[:, :, :3]),
                                 config) for frame in frames])


def _frame_metrics(frame: ValidationFrame, votes: torch.Tensor,
                   config: TrainConfig) -> dict[str, float]:
    """The :data:`METRICS` of one frame for its votes (1, N, 3), float32 on the CPU."""
    sample = frame.sample
    xyz = sample.features[:, :, :3]
    result = contrastive_loss(xyz, votes, [sample.length], [sample.seeds],
                              [np.random.default_rng([*frame.loss_seed, 2])],
                              config.model.coord_unit_m, config.loss)
    n = sample.length
    labels, _ = assign_clusters(xyz[0, :n], votes[0, :n], min(config.validation.k, n))
    return {'val_loss': float(result.loss), 'val_inlier_fraction': result.inlier_fraction,
            **{f'val_{k}': v for k, v in _score(frame, labels).items()}}
