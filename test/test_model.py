"""The DPC network: config, backbone, voting, eq. 1 cluster assignment and checkpoints."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from moransac_core.errors import ConfigError
from moransac_core.geometry.cloud import rgbd_to_cloud
from moransac_core.io.frames import Frame
from moransac_core.model import (
    CheckpointError,
    DPCConfig,
    DPCNet,
    Hierarchy,
    assign_clusters,
    assign_clusters_naive,
    build_hierarchy,
    load_checkpoint,
    prepare_input,
    save_checkpoint,
    to_network_units,
)
from moransac_core.model.backbone import FeaturePropagation, SetAbstraction, gather_points
from moransac_core.model.checkpoint import FORMAT

SMALL = DPCConfig(
    sa_centroids=(256, 64, 16, 8), sa_neighbours=(16, 16, 8, 4),
    sa_mlps=((16, 16, 32), (32, 32, 64), (64, 64, 64), (64, 64, 64)),
    fp_mlps=((64, 64), (64, 64), (64, 128), (128, 128)), vote_hidden=32)


def batch(config: DPCConfig, sizes: tuple[int, ...], seed: int = 0) -> tuple[
        torch.Tensor, Hierarchy]:
    """Random tabletop-like clouds (network units), one per entry of ``sizes`` (all equal)."""
    rng = np.random.default_rng(seed)
    features, hierarchies = [], []
    for n in sizes:
        xyz = np.column_stack([rng.uniform(-5, 5, n), rng.uniform(-4, 4, n),
                               rng.choice([0.0, 1.0, 1.5], n) + rng.normal(0, 0.01, n)])
        normals = np.tile([0.0, 0.0, -1.0], (n, 1)) + rng.normal(0, 0.05, (n, 3))
        parts = [xyz, rng.uniform(0, 1, (n, 3)), normals] if config.use_rgb else [xyz, normals]
        features.append(torch.from_numpy(np.concatenate(parts, axis=1).astype(np.float32)))
        hierarchies.append(build_hierarchy(xyz, config))
    return torch.stack(features), Hierarchy.stack(hierarchies)


def model_for(config: DPCConfig, seed: int = 0) -> DPCNet:
    torch.manual_seed(seed)  # parameter init only; tests draw data from seeded generators
    return DPCNet(config)


# --- config -------------------------------------------------------------------------------


def test_default_config_is_valid_and_round_trips() -> None:
    config = DPCConfig()
    assert config.in_channels == 9 and DPCConfig(use_rgb=False).in_channels == 6
    assert config.num_levels == 4 and config.min_points == 2048
    assert config.feature_dim == 128
    assert DPCConfig.from_dict(config.to_dict()) == config
    assert DPCConfig(sa_mlps=[[64, 64, 128]] + [[128, 128, 256]] * 3) == config


@pytest.mark.parametrize(('changes', 'field'), [
    ({'use_rgb': 1}, 'use_rgb'),
    ({'coord_unit_m': 0.0}, 'coord_unit_m'),
    ({'coord_unit_m': float('nan')}, 'coord_unit_m'),
    ({'sa_centroids': (512, 2048, 128, 32)}, 'sa_centroids'),
    ({'sa_centroids': (2048, 512, 128, 2)}, 'sa_centroids'),
    ({'sa_centroids': ()}, 'sa_centroids'),
    ({'sa_neighbours': (32, 32, 32)}, 'sa_neighbours'),
    ({'sa_neighbours': (32, 32, 32, 200)}, 'sa_neighbours'),
    ({'sa_neighbours': (32, 0, 32, 32)}, 'sa_neighbours'),
    ({'grouping': 'radius'}, 'grouping'),
    ({'sa_radius_units': (1.0, -1.0, 2.0, 4.0)}, 'sa_radius_units'),
    ({'sa_mlps': ((64,), (), (8,), (8,))}, 'sa_mlps'),
    ({'fp_mlps': ((256,), (256,), (256,), (64,))}, 'fp_mlps'),
    ({'feature_dim': 2.5}, 'feature_dim'),
    ({'vote_hidden': 0}, 'vote_hidden'),
    ({'vote_activation': 'swish'}, 'vote_activation'),
    ({'bn_momentum': 1.5}, 'bn_momentum'),
    ({'vote_init_scale': 0.0}, 'vote_init_scale'),
])
def test_config_rejects_bad_values(changes: dict[str, object], field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        DPCConfig(**changes)


def test_config_from_dict_rejects_unknown_fields() -> None:
    with pytest.raises(ConfigError, match='no field'):
        DPCConfig.from_dict({'feature_dims': 64})


# --- backbone, voting ---------------------------------------------------------------------


def test_output_shapes_for_2048_points() -> None:
    features, hierarchy = batch(SMALL, (2048, 2048))
    model = model_for(SMALL).eval()
    with torch.no_grad():
        votes, point_features = model(features, hierarchy, return_features=True)
    assert votes.shape == (2, 2048, 3)
    assert point_features.shape == (2, 2048, 128)
    assert torch.isfinite(votes).all()


def test_untrained_votes_start_small_so_clusters_start_as_plain_fps() -> None:
    features, hierarchy = batch(SMALL, (2048,), seed=2)
    spreads = {}
    for scale in (0.01, 1.0):
        model = model_for(dataclasses.replace(SMALL, vote_init_scale=scale)).train()
        with torch.no_grad():
            votes = model(features, hierarchy)[0]
        spreads[scale] = float(votes.std(dim=0).max())
    assert spreads[0.01] < 0.02 < 0.5 < spreads[1.0]  # units; points are ~0.1 units apart


def test_depth_only_config_takes_6_channels() -> None:
    config = dataclasses.replace(SMALL, use_rgb=False)
    features, hierarchy = batch(config, (300,))
    assert model_for(config).eval()(features, hierarchy).shape == (1, 300, 3)
    with pytest.raises(ValueError, match=r'\(B, N, 9\)'):
        model_for(SMALL)(features, hierarchy)


def test_forward_rejects_a_hierarchy_of_another_cloud() -> None:
    features, _ = batch(SMALL, (300,))
    _, other = batch(SMALL, (320,))
    with pytest.raises(ValueError, match='hierarchy'):
        model_for(SMALL)(features, other)


def test_gradients_reach_every_parameter() -> None:
    features, hierarchy = batch(SMALL, (300, 300), seed=1)
    model = model_for(SMALL).train()
    weights = torch.randn(features.shape[0], features.shape[1], 3,
                          generator=torch.Generator().manual_seed(0))
    (model(features, hierarchy) * weights).sum().backward()
    for name, parameter in model.named_parameters():
        assert parameter.grad is not None, name
        assert torch.isfinite(parameter.grad).all(), name
        assert parameter.grad.abs().sum() > 0, name


def test_gather_points_matches_torch_gather() -> None:
    generator = torch.Generator().manual_seed(0)
    values = torch.randn(3, 50, 7, generator=generator)
    index = torch.randint(0, 50, (3, 20, 4), generator=generator)
    expected = torch.gather(values, 1, index.reshape(3, -1, 1).expand(-1, -1, 7))
    assert torch.equal(gather_points(values, index), expected.reshape(3, 20, 4, 7))


def test_set_abstraction_rewrite_equals_grouping_first() -> None:
    features, hierarchy = batch(SMALL, (300, 300))
    layer = SetAbstraction(6, (8, 16), momentum=0.1).eval()
    with torch.no_grad():
        layer.first_norm.norm.running_mean.uniform_(-1, 1)
        xyz, rest = features[..., :3], features[..., 3:]
        args = (xyz, rest, hierarchy.sample_index[0], hierarchy.group_index[0])
        layer.project_first = True
        projected = layer(*args)[1]
        layer.project_first = False
        grouped = layer(*args)[1]
        # The reference: relative coordinates concatenated with features, one MLP, max-pool.
        centres = gather_points(xyz, hierarchy.sample_index[0])
        pairs = gather_points(features, hierarchy.group_index[0])
        pairs = torch.cat([pairs[..., :3] - centres.unsqueeze(2), pairs[..., 3:]], dim=-1)
        reference = layer.rest(layer.first_norm(layer.first(pairs))).amax(dim=2)
    torch.testing.assert_close(projected, reference, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(grouped, reference, rtol=1e-5, atol=1e-5)


def test_feature_propagation_equals_interpolate_then_concat() -> None:
    generator = torch.Generator().manual_seed(0)
    _, hierarchy = batch(SMALL, (300, 300))
    coarse = torch.randn(2, 256, 10, generator=generator)
    skip = torch.randn(2, 300, 6, generator=generator)
    layer = FeaturePropagation(10, 6, (12, 5), momentum=0.1).eval()
    index, weight = hierarchy.interp_index[0], hierarchy.interp_weight[0]
    with torch.no_grad():
        out = layer(coarse, skip, index, weight)
        interpolated = (gather_points(coarse, index) * weight.unsqueeze(-1)).sum(dim=2)
        joint = torch.cat([layer.coarse.weight, layer.skip.weight], dim=1)
        reference = layer.rest(layer.first_norm(torch.cat([interpolated, skip], -1) @ joint.t()))
    torch.testing.assert_close(out, reference, rtol=1e-5, atol=1e-5)


def permuted(hierarchy: Hierarchy, perm: torch.Tensor) -> Hierarchy:
    """The hierarchy of the cloud ``x[perm]``: level-0 indices renamed, level-0 rows moved."""
    inverse = torch.empty_like(perm)
    inverse[perm] = torch.arange(len(perm))
    return Hierarchy(
        (inverse[hierarchy.sample_index[0]], *hierarchy.sample_index[1:]),
        (inverse[hierarchy.group_index[0]], *hierarchy.group_index[1:]),
        (hierarchy.interp_index[0][:, perm], *hierarchy.interp_index[1:]),
        (hierarchy.interp_weight[0][:, perm], *hierarchy.interp_weight[1:]))


def test_votes_are_permutation_equivariant() -> None:
    features, hierarchy = batch(SMALL, (500,), seed=2)
    perm = torch.randperm(500, generator=torch.Generator().manual_seed(0))
    model = model_for(SMALL).eval()
    with torch.no_grad():
        votes = model(features, hierarchy)
        votes_permuted = model(features[:, perm], permuted(hierarchy, perm))
    torch.testing.assert_close(votes_permuted, votes[:, perm], rtol=1e-5, atol=1e-5)


def test_eval_mode_is_deterministic_and_independent_of_the_batch() -> None:
    features, hierarchy = batch(SMALL, (400, 400), seed=3)
    model = model_for(SMALL)
    model.train()
    with torch.no_grad():
        model(features, hierarchy)  # move the running statistics off their initial values
    model.eval()
    with torch.no_grad():
        first, second = model(features, hierarchy), model(features, hierarchy)
        second_cloud = Hierarchy(*(tuple(t[1:] for t in getattr(hierarchy, f.name))
                                   for f in dataclasses.fields(hierarchy)))
        alone = model(features[1:], second_cloud)
    assert torch.equal(first, second)
    torch.testing.assert_close(alone[0], first[1], rtol=1e-5, atol=1e-5)


def test_bf16_autocast_gives_float32_votes_close_to_float32() -> None:
    features, hierarchy = batch(SMALL, (300,), seed=4)
    model = model_for(SMALL).eval()
    with torch.no_grad():
        reference = model(features, hierarchy)
        with torch.autocast('cpu', dtype=torch.bfloat16):
            votes, point_features = model(features, hierarchy, return_features=True)
    assert votes.dtype == torch.float32 and point_features.dtype == torch.bfloat16
    assert (votes - reference).abs().max() <= 0.05 * reference.abs().max()


def test_train_mode_updates_batchnorm_statistics() -> None:
    features, hierarchy = batch(SMALL, (300,))
    model = model_for(SMALL).train()
    before = model.voting.norm.running_mean.clone()
    with torch.no_grad():
        model(features, hierarchy)
    assert not torch.equal(before, model.voting.norm.running_mean)


def test_prepare_input_uses_network_units(frame: Frame) -> None:
    cloud = rgbd_to_cloud(frame.rgb, frame.depth_m, frame.K, num_points=600,
                          rng=np.random.default_rng(0))
    features, hierarchy = prepare_input(cloud.features(SMALL.use_rgb), SMALL)
    assert features.shape == (1, 600, 9) and hierarchy.num_points == 600
    xyz, centre = to_network_units(cloud.xyz, SMALL)
    np.testing.assert_allclose(features[0, :, :3].numpy(), xyz, atol=1e-6)
    np.testing.assert_allclose(centre + xyz * SMALL.coord_unit_m, cloud.xyz, atol=1e-6)
    np.testing.assert_allclose(xyz.mean(axis=0), 0.0, atol=1e-4)
    np.testing.assert_array_equal(features[0, :, 3:].numpy(), cloud.features()[:, 3:])
    with pytest.raises(ValueError, match=r'\(N, 6\)'):
        prepare_input(cloud.features(True), dataclasses.replace(SMALL, use_rgb=False))


# --- eq. 1 --------------------------------------------------------------------------------


def test_assign_clusters_matches_naive() -> None:
    rng = np.random.default_rng(4)
    xyz, votes = rng.uniform(-5, 5, (3000, 3)), rng.normal(0, 0.5, (3000, 3))
    labels, seeds = assign_clusters(xyz, votes, 40, start=7)
    naive_labels, naive_seeds = assign_clusters_naive(xyz, votes, 40, start=7)
    np.testing.assert_array_equal(seeds, naive_seeds)
    np.testing.assert_array_equal(labels, naive_labels)
    assert labels.dtype == np.int64 and labels.min() >= 0 and labels.max() < 40
    np.testing.assert_array_equal(labels[seeds], np.arange(40))  # a seed joins itself


def test_assign_clusters_with_zero_votes_is_nearest_seed_on_x() -> None:
    rng = np.random.default_rng(5)
    xyz = rng.uniform(-5, 5, (1000, 3))
    labels, seeds = assign_clusters(torch.from_numpy(xyz), torch.zeros(1000, 3), 16)
    nearest = np.linalg.norm(xyz[:, None] - xyz[seeds][None], axis=-1).argmin(axis=1)
    np.testing.assert_array_equal(labels, nearest)


def test_assign_clusters_is_permutation_invariant() -> None:
    rng = np.random.default_rng(6)
    xyz, votes = rng.uniform(-5, 5, (800, 3)), rng.normal(0, 0.5, (800, 3))
    labels, seeds = assign_clusters(xyz, votes, 12)
    perm = rng.permutation(800)
    inverse = np.argsort(perm)
    labels_p, seeds_p = assign_clusters(xyz[perm], votes[perm], 12, seeds=inverse[seeds])
    np.testing.assert_array_equal(perm[seeds_p], seeds)
    np.testing.assert_array_equal(labels_p, labels[perm])


@pytest.mark.parametrize(('k', 'seeds', 'match'), [
    (0, None, 'k must be'),
    (101, None, 'k must be'),
    (3, np.array([0, 1]), r'seeds must be \(3,\)'),
    (2, np.array([4, 4]), 'distinct'),
    (2, np.array([0, 100]), 'distinct'),
])
def test_assign_clusters_rejects_bad_seeds(k: int, seeds: np.ndarray | None,
                                           match: str) -> None:
    with pytest.raises(ValueError, match=match):
        assign_clusters(np.zeros((100, 3)), np.zeros((100, 3)), k, seeds=seeds)


# --- checkpoints --------------------------------------------------------------------------


@pytest.fixture
def trained(tmp_path: Path) -> tuple[DPCNet, Path]:
    features, hierarchy = batch(SMALL, (300,))
    model = model_for(SMALL).train()
    with torch.no_grad():
        model(features, hierarchy)  # non-trivial running statistics
    path = save_checkpoint(tmp_path / 'dpc.pt', model.eval(), SMALL,
                           {'epoch': 3, 'metrics': {'loss': 0.25}, 'tags': ['a', 'b']})
    return model, path


def test_checkpoint_round_trip_gives_identical_votes(trained: tuple[DPCNet, Path]) -> None:
    model, path = trained
    loaded, config, extra = load_checkpoint(path)
    assert config == SMALL
    assert extra == {'epoch': 3, 'metrics': {'loss': 0.25}, 'tags': ['a', 'b']}
    assert not loaded.training
    features, hierarchy = batch(SMALL, (300,), seed=9)
    with torch.no_grad():
        assert torch.equal(loaded(features, hierarchy), model(features, hierarchy))
    assert path.stat().st_size < 2_000_000
    assert [p.name for p in path.parent.iterdir()] == ['dpc.pt']  # no partial file left


def test_default_checkpoint_is_a_few_megabytes(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / 'default.pt', DPCNet())
    assert 1_000_000 < path.stat().st_size < 8_000_000


def _rewrite(path: Path, change: object) -> None:
    payload = torch.load(path, weights_only=True)
    change(payload)
    torch.save(payload, path)


def _flip_a_weight(path: Path) -> None:
    data = bytearray(path.read_bytes())
    payload = torch.load(path, weights_only=True)
    needle = payload['state_dict']['voting.fc2.weight'].numpy().tobytes()
    at = bytes(data).find(needle)
    assert at > 0
    data[at] ^= 0x40
    path.write_bytes(bytes(data))


BAD_CHECKPOINTS = {
    'missing': (lambda p: p.unlink(), 'does not exist'),
    'directory': (lambda p: (p.unlink(), p.mkdir()), 'not a file'),
    'empty': (lambda p: p.write_bytes(b''), 'corrupt'),
    'garbage': (lambda p: p.write_bytes(bytes(range(256)) * 8), 'corrupt'),
    'truncated': (lambda p: p.write_bytes(p.read_bytes()[:2000]), 'corrupt'),
    'flipped weight': (_flip_a_weight, 'SHA-256'),
    'plain tensor': (lambda p: torch.save(torch.zeros(3), p), 'not a moransac'),
    'foreign dict': (lambda p: torch.save({'model': {}}, p), 'not a moransac'),
    'arbitrary object': (lambda p: torch.save({'format': FORMAT, 'x': Path('.')}, p),
                         'objects other than tensors'),
    'newer version': (lambda p: _rewrite(p, lambda d: d.update(version=99)), 'version 99'),
    'no weights': (lambda p: _rewrite(p, lambda d: d.pop('state_dict')), 'lacks state_dict'),
    'invalid config': (lambda p: _rewrite(p, lambda d: d['config'].update(vote_hidden=-1)),
                       'invalid config'),
    'unknown config key': (lambda p: _rewrite(p, lambda d: d['config'].update(colour=1)),
                           'invalid config'),
    'config of another network': (
        lambda p: _rewrite(p, lambda d: d['config'].update(use_rgb=False)), 'shape'),
    'missing tensor': (lambda p: _rewrite(p, lambda d: d['state_dict'].pop('voting.fc1.bias')),
                       '1 missing'),
}


@pytest.mark.parametrize('case', BAD_CHECKPOINTS)
def test_bad_checkpoints_raise_checkpoint_error(trained: tuple[DPCNet, Path],
                                                case: str) -> None:
    _, path = trained
    damage, match = BAD_CHECKPOINTS[case]
    damage(path)
    with pytest.raises(CheckpointError, match=match) as caught:
        load_checkpoint(path)
    message = str(caught.value)
    assert '\n' not in message and str(path) in message


def test_save_rejects_extras_that_would_not_load(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match=r"extra\['array'\] is a ndarray"):
        save_checkpoint(tmp_path / 'x.pt', DPCNet(SMALL), extra={'array': np.zeros(3)})
    with pytest.raises(CheckpointError, match='differs'):
        save_checkpoint(tmp_path / 'x.pt', DPCNet(SMALL), DPCConfig())
    assert not (tmp_path / 'x.pt').exists()
