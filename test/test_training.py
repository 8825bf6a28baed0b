"""DPC training: the contrastive loss and its twin, data stream, trainer, resume, DDP, configs."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import socket
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from helpers import analytic_frame

from moransac_core.errors import ConfigError
from moransac_core.geometry.cloud import Cloud
from moransac_core.io.frames import save_frame
from moransac_core.model import DPCNet, load_checkpoint
from moransac_core.model.checkpoint import state_digest
from moransac_core.training import (
    LossConfig,
    PseudoLabels,
    TrainConfig,
    Trainer,
    TrainingError,
    contrastive_loss,
    contrastive_loss_from_labels,
    contrastive_loss_from_labels_naive,
    contrastive_loss_naive,
    draw_seeds,
    learning_rate,
    load_train_config,
    read_log,
    train,
    training_step,
)
from moransac_core.training.config import OptimConfig, save_train_config
from moransac_core.training.data import (
    StepBatches,
    TrainingSamples,
    augment_cloud,
    collate_samples,
    resolve_sources,
)
from moransac_core.training.trainer import make_optimizer

CONFIG_DIR = Path(__file__).resolve().parents[1] / 'config' / 'train'
SMOKE = CONFIG_DIR / 'smoke.yaml'
UNIT_M = 0.1


@pytest.fixture(autouse=True)
def one_thread() -> object:
    """
    Run these small networks on one torch thread (restored afterwards).

    On a busy 2-core machine two OpenMP threads wait for each other at every parallel region
    and a tiny step can take ten times as long; one thread is as fast for these sizes.
    """
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def smoke(**changes: object) -> TrainConfig:
    """The smoke config with top-level fields replaced."""
    return dataclasses.replace(load_train_config(SMOKE), **changes)


def two_planes(n: int, seed: int) -> np.ndarray:
    """``n`` points in network units on a floor and a wall (1 unit = 0.1 m), 1 mm noise."""
    rng = np.random.default_rng(seed)
    half = n // 2
    floor = np.c_[rng.uniform(-5, 5, (half, 2)), np.zeros(half)]
    wall = np.c_[rng.uniform(-5, 5, n - half), np.full(n - half, 5.0),
                 rng.uniform(0, 5, n - half)]
    points = np.concatenate([floor, wall]) + rng.normal(0, 0.01, (n, 3))
    return points.astype(np.float32)


def ragged_batch(seed: int = 0, n: int = 600) -> tuple[torch.Tensor, torch.Tensor,
                                                       torch.Tensor, list[np.ndarray]]:
    """Two clouds of ``n`` points, the second with only ``3 n / 4`` valid, random votes."""
    rng = np.random.default_rng(seed)
    xyz = torch.from_numpy(np.stack([two_planes(n, seed), two_planes(n, seed + 1)]))
    lengths = torch.tensor([n, 3 * n // 4])
    votes = torch.from_numpy(rng.normal(0, 0.4, (2, n, 3)).astype(np.float32))
    k_max = max(8, n // 15)
    seeds = [draw_seeds(xyz[b].numpy(), int(m), 4, k_max, rng) for b, m in enumerate(lengths)]
    return xyz, votes, lengths, seeds


def generators(seed: int, count: int) -> list[np.random.Generator]:
    return [np.random.default_rng([seed, b]) for b in range(count)]


# --- the loss -----------------------------------------------------------------------------


@pytest.mark.parametrize('seed_gradient', [True, False])
def test_loss_matches_its_naive_twin(seed_gradient: bool) -> None:
    config = LossConfig(ransac_iterations=24, seed_gradient=seed_gradient)
    xyz, votes, lengths, seeds = ragged_batch()
    outputs, grads = [], []
    for function in (contrastive_loss, contrastive_loss_naive):
        v = votes.clone().requires_grad_(True)
        out = function(xyz, v, lengths, seeds, generators(7, 2), UNIT_M, config)
        out.loss.backward()
        outputs.append(out)
        grads.append(v.grad)
    fast, naive = outputs
    for a, b in zip(fast.pseudo, naive.pseudo, strict=True):
        np.testing.assert_array_equal(a.labels, b.labels)
        np.testing.assert_array_equal(a.inliers, b.inliers)
        np.testing.assert_allclose(a.planes, b.planes, atol=1e-9)
    assert 0.2 < fast.inlier_fraction < 1.0  # both terms are exercised
    torch.testing.assert_close(fast.loss, naive.loss, rtol=1e-5, atol=1e-6)
    assert fast.inlier_term == pytest.approx(naive.inlier_term, rel=1e-5)
    assert fast.outlier_term == pytest.approx(naive.outlier_term, rel=1e-5)
    torch.testing.assert_close(grads[0], grads[1], rtol=1e-5, atol=1e-7)
    assert not grads[0][1, 450:].any(), 'padding must not be scored'


def test_loss_of_a_hand_made_cluster() -> None:
    # One cluster, seed 0 at the origin: inliers at L1 distances 0 and 2, outliers at 1 and 4.
    xyz = torch.tensor([[[0.0, 0, 0], [1, 1, 0], [0.5, 0.5, 0], [2, 2, 0]]])
    pseudo = [PseudoLabels(np.zeros(4, np.int64), np.array([0]),
                           np.array([True, True, False, False]), np.zeros((1, 4)))]
    loss, pull, push = contrastive_loss_from_labels(xyz, torch.zeros_like(xyz), pseudo, 3.0)
    assert float(pull) == pytest.approx((0 + 2) / 2)
    assert float(push) == pytest.approx((3 - 1 + 0) / 2)
    assert float(loss) == pytest.approx(2.0)
    # A second, empty-of-outliers cluster halves the mean over K (1/K counts every cluster).
    xyz2 = torch.cat([xyz, torch.tensor([[[9.0, 9, 9]]])], dim=1)
    pseudo2 = [PseudoLabels(np.array([0, 0, 0, 0, 1]), np.array([0, 4]),
                            np.array([True, True, False, False, True]), np.zeros((2, 4)))]
    loss2, _, _ = contrastive_loss_from_labels(xyz2, torch.zeros_like(xyz2), pseudo2, 3.0)
    assert float(loss2) == pytest.approx(1.0)
    naive2, _, _ = contrastive_loss_from_labels_naive(xyz2, torch.zeros_like(xyz2), pseudo2, 3.0)
    assert float(naive2) == pytest.approx(1.0)


def test_loss_vanishes_as_inliers_collapse_onto_their_seed() -> None:
    # A single plane: every cluster is all inliers. Votes t * (x_seed - x) move each point a
    # share t towards its seed, which keeps eq. 1's assignment, so L(t) = (1 - t) L(0).
    rng = np.random.default_rng(3)
    points = np.c_[rng.uniform(-4, 4, (800, 2)), np.zeros(800)].astype(np.float32)
    xyz = torch.from_numpy(points)[None]
    seeds = [draw_seeds(points, 800, 24, 24, rng)]
    config = LossConfig(ransac_iterations=16)
    zero = contrastive_loss(xyz, torch.zeros_like(xyz), [800], seeds, generators(1, 1), UNIT_M,
                            config)
    assert zero.inlier_fraction == 1.0 and zero.loss > 0.3
    towards = torch.from_numpy(points[seeds[0][zero.pseudo[0].labels]] - points)[None]
    losses = [float(contrastive_loss(xyz, t * towards, [800], seeds, generators(1, 1), UNIT_M,
                                     config).loss) for t in (0.0, 0.5, 0.9, 1.0)]
    assert losses == pytest.approx([float(zero.loss) * (1 - t) for t in (0.0, 0.5, 0.9, 1.0)],
                                   abs=1e-5)
    assert losses[-1] < 1e-6


def test_outliers_beyond_the_margin_cost_nothing() -> None:
    xyz = torch.tensor([[[0.0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]]])
    pseudo = [PseudoLabels(np.zeros(3, np.int64), np.array([0]),
                           np.array([True, False, False]), np.zeros((1, 4)))]
    near = torch.zeros_like(xyz)
    far = torch.tensor([[[0.0, 0, 0], [5.0, 0, 0], [-4.0, 1.0, 0]]])  # L1 >= alpha = 3
    assert float(contrastive_loss_from_labels(xyz, near, pseudo, 3.0)[0]) > 2.5
    assert float(contrastive_loss_from_labels(xyz, far, pseudo, 3.0)[0]) == 0.0


def test_gradient_flows_only_through_the_votes() -> None:
    xyz, votes, lengths, seeds = ragged_batch(seed=4, n=80)
    config = LossConfig(ransac_iterations=16)
    votes = votes.double().requires_grad_(True)
    xyz = xyz.double()
    out = contrastive_loss(xyz, votes, lengths, seeds, generators(2, 2), UNIT_M, config)
    assert not xyz.requires_grad and xyz.grad is None
    assert all(isinstance(p.labels, np.ndarray) for p in out.pseudo)  # labels: no graph
    # With the pseudo-labels fixed the loss is a plain function of the votes: check its
    # gradient against finite differences (assignment and RANSAC are outside autograd).
    assert torch.autograd.gradcheck(
        lambda v: contrastive_loss_from_labels(xyz, v, out.pseudo, config.alpha_units)[0],
        (votes,), eps=1e-6, atol=1e-5)
    # seed_gradient=False: the voted seeds are constants, so a seed row gets gradient only
    # from its own distance to itself, which is identically zero.
    v = votes.detach().clone().requires_grad_(True)
    contrastive_loss_from_labels(xyz, v, out.pseudo, 3.0, seed_gradient=False)[0].backward()
    for b, p in enumerate(out.pseudo):
        assert not v.grad[b, p.seeds].any()
    v.grad = None
    contrastive_loss_from_labels(xyz, v, out.pseudo, 3.0, seed_gradient=True)[0].backward()
    assert v.grad[0, out.pseudo[0].seeds].abs().sum() > 0


def test_training_step_updates_every_parameter_from_the_votes_only() -> None:
    config = smoke()
    dataset = TrainingSamples(resolve_sources(config.data, None), config)
    batch = collate_samples([dataset[0], dataset[1]])
    torch.manual_seed(0)
    model = DPCNet(config.model).train()
    before = {k: v.clone() for k, v in model.state_dict().items()}
    result = training_step(model, make_optimizer(model, config.optim), batch, config,
                           torch.device('cpu'))
    assert not batch.features.requires_grad and batch.features.grad is None
    assert np.isfinite(result.loss) and set(result.seconds) == {'data', 'forward', 'ransac',
                                                                 'backward'}
    unchanged = [n for n, p in model.named_parameters() if torch.equal(p, before[n])]
    assert unchanged == []


# --- data -----------------------------------------------------------------------------------


def test_sample_stream_is_deterministic_and_split_across_ranks() -> None:
    config = smoke()
    dataset = TrainingSamples(resolve_sources(config.data, None), config)
    a, b = dataset[5], dataset[5]
    torch.testing.assert_close(a.features, b.features)
    np.testing.assert_array_equal(a.seeds, b.seeds)
    assert a.length == 1024 and config.loss.k_min <= len(a.seeds) <= config.loss.k_max
    ranks = [list(StepBatches(2, 3, 6, rank, 2)) for rank in (0, 1)]
    flat = [s for r in ranks for batch in r for s in batch]
    assert sorted(flat) == list(range(3 * 4, 6 * 4))  # steps 3..5, 4 samples each, no overlap
    # Synthetic frames never repeat, across epochs too, and come from seeds >= 1000 only.
    names = set()
    for s in range(3 * len(dataset)):
        source, item, epoch = dataset.locate(s)
        overall = epoch * dataset.sources[source].share + item
        names.add(overall)
    assert len(names) == 3 * len(dataset)
    assert dataset[0].name.startswith('synth_1000_')


def test_augmentation_moves_normals_with_the_points() -> None:
    rng = np.random.default_rng(0)
    xyz = rng.uniform(-0.3, 0.3, (500, 3)).astype(np.float32) + np.float32([0, 0, 0.8])
    normals = rng.normal(size=(500, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    normals[np.einsum('ij,ij->i', normals, xyz) > 0] *= -1
    cloud = Cloud(xyz, rng.uniform(0, 1, (500, 3)).astype(np.float32),
                  normals.astype(np.float32), np.arange(500), (10, 50))
    from moransac_core.training.config import AugmentConfig

    out = augment_cloud(cloud, AugmentConfig(roll_deg_max=180, mirror_probability=0.5),
                        np.random.default_rng(1))
    np.testing.assert_allclose(out.xyz[:, 2], xyz[:, 2], atol=1e-6)  # about the optical axis
    np.testing.assert_allclose(np.linalg.norm(out.xyz, axis=1), np.linalg.norm(xyz, axis=1),
                               rtol=1e-5)
    np.testing.assert_allclose(np.einsum('ij,ij->i', out.normals, out.xyz),
                               np.einsum('ij,ij->i', normals, xyz), atol=1e-5)
    assert not np.allclose(out.xyz, xyz) and out.rgb.min() >= 0 and out.rgb.max() <= 1


def _write_png_pairs(folder: Path, count: int) -> None:
    from PIL import Image

    folder.mkdir(parents=True)
    frame = analytic_frame()
    height, width = frame.shape
    for i in range(count):
        Image.fromarray(frame.rgb).save(folder / f'{i:04d}-color.png')
        depth_mm = np.round(frame.depth_m * 1000 + i).astype(np.uint16)
        Image.fromarray(depth_mm).save(folder / f'{i:04d}-depth.png')
    (folder / 'camera_params.json').write_text(json.dumps({
        'img_width': width, 'img_height': height, 'fx': float(frame.K[0, 0]),
        'fy': float(frame.K[1, 1]), 'x_offset': float(frame.K[0, 2]),
        'y_offset': float(frame.K[1, 2])}))


def test_frame_folders_need_no_labels_and_are_cached_once(tmp_path: Path) -> None:
    _write_png_pairs(tmp_path / 'lab', 4)
    npz = tmp_path / 'npz'
    for i in range(3):
        frame = analytic_frame()
        save_frame(npz / f'f{i}.npz', dataclasses.replace(frame, labels=None, objects=None))
    config = smoke(data=dataclasses.replace(smoke().data, sources=(
        {'kind': 'frames', 'path': str(tmp_path / 'lab'), 'holdout_every': 4, 'repeat': 2},
        {'kind': 'frames', 'path': str(npz)})))
    cache = tmp_path / 'cache'
    sources = resolve_sources(config.data, cache)
    assert [len(s.paths) for s in sources] == [3, 3]  # the 4th PNG pair is held out
    assert [s.share for s in sources] == [6, 3]
    again = resolve_sources(config.data, cache, build_cache=False)
    assert again == sources
    dataset = TrainingSamples(sources, config)
    assert len(dataset) == 9
    sample = dataset[0]
    assert sample.features.shape == (1, 1024, 9) and sample.length == 1024
    with pytest.raises(TrainingError, match='no such file'):
        resolve_sources(dataclasses.replace(config.data, sources=(
            {'kind': 'frames', 'path': str(tmp_path / 'missing')},)), cache)


# --- the trainer ----------------------------------------------------------------------------


def test_smoke_run_writes_checkpoints_and_log(tmp_path: Path) -> None:
    config = smoke(data=dataclasses.replace(smoke().data, num_workers=1))  # a loader worker
    final = train(config, tmp_path / 'run')
    _, model_config, extra = load_checkpoint(final)
    assert model_config == config.model and extra['train']['step'] == 4
    assert 'optimizer' not in extra['train']
    _, _, last = load_checkpoint(tmp_path / 'run' / 'last.pt')
    assert last['train']['optimizer']['state'] and last['train']['step'] == 4
    rows = read_log(tmp_path / 'run' / 'log.csv')
    assert [r['step'] for r in rows] == ['0', '1', '2', '3', '4']
    assert rows[0]['loss'] == '' and float(rows[0]['val_voi']) > 0
    assert all(float(r['loss']) > 0 and float(r['lr']) == 1e-3 for r in rows[1:])
    assert rows[2]['val_sc'] and not rows[3]['val_sc'] and rows[4]['val_sc']
    baseline = json.loads((tmp_path / 'run' / 'validation_baseline.json').read_text())
    assert 0 < baseline['val_ri'] <= 1
    assert load_train_config(tmp_path / 'run' / 'train_config.yaml') == config
    with pytest.raises(TrainingError, match='already holds a run'):
        train(config, tmp_path / 'run')


def test_loss_of_a_fixed_batch_falls_when_overfitting() -> None:
    config = smoke(optim=OptimConfig(lr=1e-2))
    dataset = TrainingSamples(resolve_sources(config.data, None), config)
    batch = collate_samples([dataset[0], dataset[1]])
    torch.manual_seed(0)
    model = DPCNet(config.model).train()
    optimizer = make_optimizer(model, config.optim)
    losses = [training_step(model, optimizer, batch, config, torch.device('cpu')).loss
              for _ in range(80)]
    # The pseudo-labels follow the votes, so single steps jump by about 5 %. Over 80 steps
    # the mean of the last ten fell 13 to 40 % below the first three under six init seeds,
    # one or two threads and AVX-512, AVX2 or scalar kernels (MKL, oneDNN, ATen); a model
    # that does not learn keeps its first loss. 5 % is under half the smallest drop seen.
    assert np.mean(losses[-10:]) < 0.95 * np.mean(losses[:3]), losses


def test_resume_continues_the_step_count_and_reproduces_the_next_loss(tmp_path: Path) -> None:
    config = smoke(validation=dataclasses.replace(smoke().validation, every_steps=0),
                   keep_checkpoints=True)
    train(config, tmp_path / 'whole')
    whole = read_log(tmp_path / 'whole' / 'log.csv')
    resumed = tmp_path / 'resumed'
    resumed.mkdir()
    shutil.copyfile(tmp_path / 'whole' / 'checkpoints' / 'step_0000002.pt', resumed / 'last.pt')
    with pytest.raises(TrainingError, match='cannot resume'):
        train(config, tmp_path / 'empty', resume=True)
    final = train(config, resumed, resume=True)
    assert load_checkpoint(final)[2]['train']['step'] == 4
    rows = read_log(resumed / 'log.csv')
    assert [r['step'] for r in rows] == ['3', '4']
    assert [r['loss'] for r in rows] == [r['loss'] for r in whole[2:]]
    a = load_checkpoint(tmp_path / 'whole' / 'final.pt')[0].state_dict()
    b = load_checkpoint(final)[0].state_dict()
    assert state_digest(a) == state_digest(b)


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return int(sock.getsockname()[1])


def _ddp_worker(rank: int, world: int, port: int, config_path: str, out_dir: str) -> None:
    os.environ.update({'RANK': str(rank), 'LOCAL_RANK': str(rank), 'WORLD_SIZE': str(world),
                       'MASTER_ADDR': '127.0.0.1', 'MASTER_PORT': str(port)})
    trainer = Trainer(load_train_config(config_path), out_dir)
    initial = state_digest(trainer.model.state_dict())
    trainer.run()
    params = {k: v for k, v in trainer.model.state_dict().items() if 'running' not in k}
    Path(out_dir, f'rank{rank}.json').write_text(json.dumps({
        'initial': initial, 'params': state_digest(params),
        'seen': trainer.context.world_size}))


def test_two_process_gloo_run_keeps_parameters_identical(tmp_path: Path) -> None:
    config = smoke(max_steps=2, threads=1, checkpoint_every_steps=0,
                   data=dataclasses.replace(smoke().data, batch_size=1),
                   validation=dataclasses.replace(smoke().validation, every_steps=0))
    config_path = save_train_config(tmp_path / 'ddp.yaml', config)
    out = tmp_path / 'ddp'
    torch.multiprocessing.spawn(_ddp_worker, args=(2, _free_port(), str(config_path), str(out)),
                                nprocs=2, join=True)
    ranks = [json.loads((out / f'rank{r}.json').read_text()) for r in (0, 1)]
    assert ranks[0]['seen'] == ranks[1]['seen'] == 2
    assert ranks[0]['params'] == ranks[1]['params']
    assert ranks[0]['params'] != ranks[0]['initial']  # it did train
    rows = read_log(out / 'log.csv')
    assert [r['samples'] for r in rows] == ['2', '4']  # 2 ranks x batch 1 per step
    assert (out / 'final.pt').is_file()


# --- configs --------------------------------------------------------------------------------


@pytest.mark.parametrize('text, key', [
    ('max_step: 3', 'train.max_step'),
    ('loss: {alpah: 3}', 'train.loss.alpah'),
    ('data: {sources: [{kind: synthetic, seeds: 5}]}', 'data.sources[0].seeds'),
    ('model: {centroids: [1]}', 'centroids'),
    ('validation: {synthetic: {image_width: 10}}', 'image_width'),
])
def test_unknown_config_keys_are_rejected(tmp_path: Path, text: str, key: str) -> None:
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError, match=key.replace('[', r'\[').replace(']', r'\]')):
        load_train_config(path)


@pytest.mark.parametrize('values, message', [
    ({'data': {'sources': [{'kind': 'synthetic', 'seed_start': 1}]}}, 'seed_start'),
    ({'validation': {'seed_start': 1}}, '900..999'),
    ({'max_steps': None, 'epochs': None}, 'exactly one'),
    ({'loss': {'k_min': 10, 'k_max': 5}}, 'k_max'),
    ({'data': {'num_points': 1000}}, 'num_points'),
    ({'data': {'sources': [{'kind': 'frames'}]}}, 'path'),
])
def test_bad_config_values_are_rejected(values: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        TrainConfig.from_dict(values)


def test_shipped_configs_load_and_follow_the_seed_rules() -> None:
    configs = {path.stem: load_train_config(path) for path in CONFIG_DIR.glob('*.yaml')}
    assert {'smoke', 'synthetic_cpu', 'ocid'} <= set(configs)
    for config in configs.values():
        assert TrainConfig.from_dict(yaml.safe_load(yaml.safe_dump(config.to_dict()))) == config
    paper = configs['ocid']
    assert (paper.epochs, paper.optim.lr, paper.optim.weight_decay) == (10, 1e-5, 1e-5)
    assert paper.data.num_points == 32768 and paper.data.sources[0].kind == 'frames'
    assert (paper.loss.k_min, paper.loss.k_max, paper.loss.alpha_units) == (8, 196, 3.0)
    cpu = configs['synthetic_cpu']
    assert cpu.model == DPCNet().config  # the default network, as inference expects
    assert all(s.seed_start >= 1000 for s in cpu.data.sources if s.kind == 'synthetic')


def test_learning_rate_schedules() -> None:
    cosine = OptimConfig(lr=1e-3, lr_schedule='cosine', warmup_steps=10, min_lr_fraction=0.1)
    assert learning_rate(cosine, 0, 100) == pytest.approx(1e-4)
    assert learning_rate(cosine, 9, 100) == pytest.approx(1e-3)
    assert learning_rate(cosine, 99, 100) == pytest.approx(1e-4, rel=0.01)
    assert learning_rate(OptimConfig(lr=2e-5), 50, 100) == 2e-5


def test_cluster_purity_counts_pixels_of_each_clusters_main_plane() -> None:
    from moransac_core.training.validation import cluster_purity

    planes = np.array([[1, 1, 2, 2], [1, 1, 2, -1]])
    assert cluster_purity(np.array([[1, 1, 2, 2], [1, 1, 2, 2]]), planes) == 1.0
    # cluster 1 straddles planes 1 (4 px) and 2 (1 px); cluster 2 holds 2 px of plane 2
    mixed = np.array([[1, 1, 1, 2], [1, 1, 2, 0]])
    assert cluster_purity(mixed, planes) == pytest.approx(6 / 7)
    assert np.isnan(cluster_purity(np.zeros((2, 4), int), planes))
