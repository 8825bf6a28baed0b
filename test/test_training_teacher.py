"""DPC training with segment labels (teacher, ground truth) in the inference regime."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from moransac_core.errors import ConfigError
from moransac_core.io.frames import save_frame
from moransac_core.synthetic import generate_frame
from moransac_core.synthetic.config import SyntheticConfig
from moransac_core.training import (
    TrainConfig,
    contrastive_loss_from_labels,
    contrastive_loss_from_labels_naive,
    load_train_config,
    read_log,
    train,
)
from moransac_core.training import labels as labels_module
from moransac_core.training.config import DataConfig, LossConfig
from moransac_core.training.data import (
    TrainingSamples,
    part_seeds,
    prepare_inference_sample,
    resolve_sources,
)
from moransac_core.training.labels import SegmentLabeller, point_segments
from moransac_core.training.losses import (
    assign_in_parts,
    assign_in_parts_naive,
    pseudo_labels,
    pseudo_labels_naive,
    segment_inliers,
    segment_inliers_naive,
)

CONFIG_DIR = Path(__file__).resolve().parents[1] / 'config' / 'train'
SMOKE = CONFIG_DIR / 'smoke.yaml'
TINY = {'image_width_px': 160, 'image_height_px': 120, 'fx_px': 153.75, 'fy_px': 153.75,
        'cx_px': 80.0, 'cy_px': 60.0, 'curved_mesh_segments': 16}
"""The smoke config's tiny camera (19200 pixels)."""


@pytest.fixture(autouse=True)
def one_thread() -> object:
    """One torch thread for these small networks (see test_training.py), restored after."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope='module')
def tiny_frame() -> object:
    """A tiny synthetic frame with plane labels (test seed 7, never a training seed)."""
    return generate_frame(7, 0, SyntheticConfig(**TINY))


def inference_smoke(label_source: str, **data: object) -> TrainConfig:
    """The smoke config in the inference regime (small cloud) with ``label_source``."""
    values = load_train_config(SMOKE).to_dict()
    values['data'].update({'regime': 'inference', 'cloud_points': 4096, 'num_points': 1024,
                           'seeds_per_part': 16, **data})
    values['loss']['label_source'] = label_source
    values['validation'].update(every_steps=4, num_frames=1)
    return TrainConfig.from_dict(values)


# --- labels -----------------------------------------------------------------------------------


def test_ground_truth_labels_are_the_frames_plane_labels(tiny_frame: object) -> None:
    image = SegmentLabeller('ground_truth')(tiny_frame, 'key')
    assert image.shape == tiny_frame.shape and image.dtype == np.int32
    assert np.array_equal(image, tiny_frame.labels)
    assert len(np.unique(image[image > 0])) >= 3  # several faces
    pixels = np.array([0, 5, 19199])
    assert np.array_equal(point_segments(image, pixels), image.reshape(-1)[pixels])


def test_teacher_labels_are_cached_and_reused(tiny_frame: object, tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []
    original = labels_module.teacher_label_image

    def counted(frame: object) -> np.ndarray:
        calls.append(1)
        return original(frame)

    monkeypatch.setattr(labels_module, 'teacher_label_image', counted)
    labeller = SegmentLabeller('teacher', tmp_path / 'cache')
    first = labeller(tiny_frame, 'synthetic|tiny', 'tiny')
    assert first.shape == tiny_frame.shape and first.dtype == np.int32
    assert (first > 0).mean() > 0.5 and len(np.unique(first[first > 0])) >= 2
    second = labeller(tiny_frame, 'synthetic|tiny', 'tiny')
    again = SegmentLabeller('teacher', tmp_path / 'cache')(tiny_frame, 'synthetic|tiny')
    assert len(calls) == 1 and labeller.computed == 1  # the second call read the cache
    assert np.array_equal(first, second) and np.array_equal(first, again)
    assert len(list((tmp_path / 'cache').glob('*.npz'))) == 1
    # A frame without labels under ground_truth falls back to the (cached) teacher.
    unlabeled = dataclasses.replace(tiny_frame, labels=None)
    fallback = SegmentLabeller('ground_truth', tmp_path / 'cache')(unlabeled, 'synthetic|tiny')
    assert np.array_equal(fallback, first) and len(calls) == 1


# --- inliers by segment, eq. 1 within parts, the loss and its twin ----------------------------


def two_faces(n: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Points (network units) on a floor (segment 1) and a wall (segment 2), one cluster."""
    rng = np.random.default_rng(0)
    half = n // 2
    floor = np.c_[rng.uniform(0, 1, (half, 2)), np.zeros(half)]
    wall = np.c_[rng.uniform(0, 1, n - half), np.ones(n - half), rng.uniform(0, 1, n - half)]
    return np.r_[floor, wall], np.r_[np.ones(half, np.int64), np.full(n - half, 2)]


def test_a_cluster_straddling_two_faces_has_the_other_face_as_outliers() -> None:
    xyz, segments = two_faces()
    config = LossConfig(label_source='ground_truth')
    for seed, own in ((3, 1), (150, 2)):
        pseudo = pseudo_labels(xyz, np.zeros_like(xyz), np.array([seed]), 0.1, config,
                               np.random.default_rng(0), segments=segments)
        assert (pseudo.labels == 0).all()  # one seed: one cluster over both faces
        assert np.array_equal(pseudo.inliers, segments == own)
    none = segments.copy()
    none[3] = 0  # a seed without a segment: its whole cluster is outliers
    assert not segment_inliers(np.zeros(len(xyz), np.int64), np.array([3]), none).any()
    none[:10] = -1
    mask = segment_inliers(np.zeros(len(xyz), np.int64), np.array([150]), none)
    assert np.array_equal(mask, none == 2)


def random_cloud(seed: int, n: int = 500) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    xyz = rng.uniform(-3, 3, (n, 3))
    votes = rng.normal(0, 0.4, (n, 3))
    parts = rng.integers(0, 3, n)
    segments = rng.integers(-1, 6, n)
    seeds, seed_parts = part_seeds(xyz, parts, 12, rng)
    return xyz, votes, parts, segments, seeds, seed_parts


@pytest.mark.parametrize('seed', [0, 1])
def test_segment_loss_in_parts_matches_its_naive_twin(seed: int) -> None:
    xyz, votes, parts, segments, seeds, seed_parts = random_cloud(seed)
    assert np.array_equal(assign_in_parts(xyz, votes, seeds, seed_parts, parts),
                          assign_in_parts_naive(xyz, votes, seeds, seed_parts, parts))
    config = LossConfig(label_source='teacher')
    rows = []
    for twin in (pseudo_labels, pseudo_labels_naive):
        pseudo = twin(xyz, votes, seeds, 0.1, config, np.random.default_rng(0), parts=parts,
                      seed_parts=seed_parts, segments=segments)
        rows.append(pseudo)
    fast, slow = rows
    assert np.array_equal(fast.labels, slow.labels)
    assert np.array_equal(fast.inliers, slow.inliers)
    assert np.array_equal(fast.inliers, segment_inliers_naive(fast.labels, seeds, segments))
    assert (parts[seeds[fast.labels]] == parts).all()  # every point joined a seed of its part
    x = torch.tensor(xyz[None])
    results = []
    for scorer in (contrastive_loss_from_labels, contrastive_loss_from_labels_naive):
        v = torch.tensor(votes[None], requires_grad=True)
        loss, pull, push = scorer(x, v, [fast], 3.0)
        loss.backward()
        results.append((loss.detach(), pull, push, v.grad))
    for a, b in zip(*results, strict=True):
        torch.testing.assert_close(a, b)


# --- the inference-regime sample ----------------------------------------------------------------


def test_inference_regime_sample_has_three_parts_of_64_seeds(tiny_frame: object) -> None:
    config = inference_smoke('ground_truth', seeds_per_part=64)
    sample = prepare_inference_sample(tiny_frame, np.random.default_rng(0), config.data, None,
                                      config.model, label_image=tiny_frame.labels)
    assert sample.features.shape == (1, 1024, 9) and sample.length == 1024
    assert sorted(np.unique(sample.parts)) == [0, 1, 2]
    assert np.array_equal(np.unique(sample.seed_parts, return_counts=True)[1], [64, 64, 64])
    assert np.array_equal(sample.parts[sample.seeds], sample.seed_parts)
    assert len(np.unique(sample.seeds)) == 192 and sample.segments.shape == (1024,)
    # A tiny cloud: a part of fewer than 64 points gets one seed per point.
    tiny = dataclasses.replace(config.data, cloud_points=100, num_points=100, min_valid_points=3)
    model = dataclasses.replace(config.model, sa_centroids=(64, 16, 4))
    small = prepare_inference_sample(tiny_frame, np.random.default_rng(0), tiny, None, model,
                                     label_image=tiny_frame.labels)
    sizes = np.bincount(small.parts)
    assert small.length == 100 and len(sizes) == 3 and sizes.min() < 64
    assert np.array_equal(np.unique(small.seed_parts, return_counts=True)[1],
                          np.minimum(sizes, 64))


def test_config_values_of_the_new_options() -> None:
    with pytest.raises(ConfigError, match=r'LossConfig.label_source must be one of'):
        LossConfig(label_source='gt')
    with pytest.raises(ConfigError, match=r'DataConfig.regime must be one of'):
        DataConfig(regime='infer')
    with pytest.raises(ConfigError, match=r'DataConfig.seeds_per_part must be an int >= 1'):
        DataConfig(seeds_per_part=0)
    recipe = load_train_config(CONFIG_DIR / 'synthetic_cpu_teacher.yaml')
    assert recipe.data.regime == 'inference' and recipe.loss.label_source == 'ground_truth'
    assert (recipe.data.num_parts, recipe.data.seeds_per_part) == (3, 64)
    assert recipe.data.cloud_points == 32768
    assert all(s.kind != 'synthetic' or s.seed_start >= 1000 for s in recipe.data.sources)
    for name in ('ocid', 'synthetic_cpu', 'synthetic_cpu_depth', 'smoke'):
        old = load_train_config(CONFIG_DIR / f'{name}.yaml')
        assert old.data.regime == 'paper' and old.loss.label_source == 'ransac'


# --- smoke runs -----------------------------------------------------------------------------


@pytest.mark.parametrize('label_source', ['teacher', 'ground_truth'])
def test_smoke_run_writes_weights_inference_loads(label_source: str, tmp_path: Path,
                                                  tiny_frame: object) -> None:
    from moransac_core.inference import MORansacConfig, MORansacSegmenter
    from moransac_core.inference.frame import PipelineConfig, segment_frame

    npz = tmp_path / 'npz'
    save_frame(npz / 'real.npz', dataclasses.replace(tiny_frame, labels=None, objects=None))
    sources = ({'kind': 'synthetic', 'seed_start': 1000, 'frames_per_epoch': 2,
                'synthetic': TINY},
               {'kind': 'frames', 'path': str(npz), 'repeat': 6})  # no labels: the teacher
    config = inference_smoke(label_source, sources=sources)
    dataset = TrainingSamples(resolve_sources(config.data, None), config, tmp_path / 'cache')
    assert dataset[0].segments is not None
    final = train(config, tmp_path / 'run')
    rows = read_log(tmp_path / 'run' / 'log.csv')
    assert [r['step'] for r in rows] == ['0', '1', '2', '3', '4']
    assert 0 < float(rows[-1]['val_regime_purity']) <= 1 and rows[-1]['val_regime_loss']
    assert (tmp_path / 'run' / 'teacher_cache').is_dir()  # the unlabeled frame's teacher
    segmenter = MORansacSegmenter(MORansacConfig(
        weights_path=final, network_scope='cloud', max_network_points=1024, precision='fp32'))
    result = segment_frame(tiny_frame, segmenter, PipelineConfig(num_points=4096))
    assert result.labels.shape == tiny_frame.shape and result.labels.max() > 0
