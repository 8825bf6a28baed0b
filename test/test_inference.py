"""MO-RANSAC inference: the segmenter of the three variants, its stages and its registry."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree

from moransac_core.errors import ConfigError, MethodUnavailableError
from moransac_core.geometry.cloud import Cloud, estimate_normals
from moransac_core.geometry.planes import fit_plane_svd
from moransac_core.inference import (
    STAGES,
    MORansacConfig,
    MORansacSegmenter,
    fit_cluster_planes,
    fit_planes_by_label,
    split_parts,
)
from moransac_core.inference.methods import METHODS, make_segmenter
from moransac_core.inference.segmenter import Segmentation
from moransac_core.model import DPCConfig, DPCNet, save_checkpoint

SMALL = dict(sa_centroids=(256, 64, 16, 8), sa_neighbours=(16, 16, 8, 4),
             sa_mlps=((16, 16, 32), (32, 32, 64), (64, 64, 64), (64, 64, 64)),
             fp_mlps=((64, 64), (64, 64), (64, 64), (64, 64)), feature_dim=64, vote_hidden=32)
"""A DPC small enough for tests (needs 256 points per part)."""

FACES = ('table', 'top', 'front', 'side')


def box_scene(seed: int = 0, density: float = 20000.0, noise_m: float = 0.002) -> tuple[
        Cloud, np.ndarray]:
    """
    Build a box (24 x 18 x 12 cm) on a table, seen obliquely: table, top, front, side.

    Points are uniform on each surface (``density`` per square metre), with isotropic
    Gaussian noise, in the optical frame of a camera about 0.9 m away; normals come from
    :func:`estimate_normals`. Returns the cloud and the (N,) face of every point (FACES).
    """
    rng = np.random.default_rng(seed)
    hx, hy, h = 0.12, 0.09, 0.12

    def rect(u: tuple[float, float], v: tuple[float, float], axis: int,
             value: float) -> np.ndarray:
        count = rng.poisson(density * (u[1] - u[0]) * (v[1] - v[0]))
        coords = [rng.uniform(*u, count), rng.uniform(*v, count)]
        coords.insert(axis, np.full(count, value))
        return np.column_stack(coords)

    table = rect((-0.4, 0.4), (-0.35, 0.35), 2, 0.0)
    table = table[~((np.abs(table[:, 0]) < hx) & (np.abs(table[:, 1]) < hy))]
    faces = [table, rect((-hx, hx), (-hy, hy), 2, h), rect((-hx, hx), (0, h), 1, -hy),
             rect((-hy, hy), (0, h), 0, hx)]
    world = np.concatenate(faces)
    world += rng.normal(0, noise_m, world.shape)
    truth = np.concatenate([np.full(len(f), i) for i, f in enumerate(faces)])
    camera = np.array([0.45, -0.55, 0.65])
    forward = (np.array([0, 0, 0.05]) - camera) / np.linalg.norm([0, 0, 0.05] - camera)
    right = np.cross(forward, [0, 0, 1.0])
    right /= np.linalg.norm(right)
    R_cam_world = np.stack([right, np.cross(forward, right), forward])  # x right, y down
    xyz = ((world - camera) @ R_cam_world.T).astype(np.float32)
    colour = np.where(truth[:, None] == 0, [0.55, 0.4, 0.3], [0.8, 0.15, 0.1])
    rgb = np.clip(colour + rng.normal(0, 0.02, colour.shape), 0, 1).astype(np.float32)
    cloud = Cloud(xyz, rgb, estimate_normals(xyz, 30), np.arange(len(xyz)), (1, len(xyz)))
    return cloud, truth


@pytest.fixture(scope='module')
def scene() -> tuple[Cloud, np.ndarray]:
    return box_scene()


def random_checkpoint(path: Path, use_rgb: bool = True, seed: int = 0) -> Path:
    """Save a randomly initialised small DPC whose votes spread over a few centimetres."""
    torch.manual_seed(seed)  # parameter init only
    model = DPCNet(DPCConfig(use_rgb=use_rgb, **SMALL)).eval()
    with torch.no_grad():  # at init the votes are nearly constant (about 0.5 mm apart)
        model.voting.norm.weight.fill_(30.0)
    return save_checkpoint(path, model)


def assert_valid(segmentation: Segmentation, cloud: Cloud) -> None:
    labels, planes = segmentation.labels, segmentation.planes
    assert labels.shape == (len(cloud),) and labels.dtype == np.int32
    assert planes.dtype == np.float64 and planes.shape == (labels.max(initial=0), 4)
    assert labels.min(initial=0) >= 0
    np.testing.assert_array_equal(np.unique(labels[labels > 0]),
                                  np.arange(1, len(planes) + 1))  # compact, none empty
    np.testing.assert_allclose(np.linalg.norm(planes[:, :3], axis=1), 1, atol=1e-9)
    assert (planes[:, 3] >= 0).all()  # normals face the camera at the origin
    sizes = np.bincount(labels)[1:]
    assert (np.diff(sizes) <= 0).all()  # numbered by decreasing size


# --- fps-postprocess: works without weights --------------------------------------------------


def test_fps_postprocess_recovers_every_face_of_a_box(scene) -> None:
    cloud, truth = scene
    segmenter = make_segmenter('fps-postprocess')
    segmentation = segmenter.segment(cloud)
    assert_valid(segmentation, cloud)
    majority = []
    for face, name in enumerate(FACES):
        values, counts = np.unique(segmentation.labels[truth == face], return_counts=True)
        share = counts.max() / counts.sum()
        assert values[counts.argmax()] > 0 and share >= 0.9, (name, share)
        majority.append(int(values[counts.argmax()]))
    assert len(set(majority)) == 4  # four different planes
    for face, label in enumerate(majority):  # each plane fits its face to the noise
        points = cloud.xyz[truth == face].astype(np.float64)
        plane = segmentation.planes[label - 1]
        assert np.sqrt(np.mean((points @ plane[:3] + plane[3]) ** 2)) < 0.004
    assert set(segmenter.last_stage_seconds) == set(STAGES)
    assert all(v >= 0 for v in segmenter.last_stage_seconds.values())


def test_same_seed_gives_the_same_labels(scene) -> None:
    cloud, _ = scene
    config = MORansacConfig(variant='fps-postprocess')
    first = MORansacSegmenter(config, seed=3)
    labels = first.segment(cloud).labels
    np.testing.assert_array_equal(first.segment(cloud).labels, labels)
    np.testing.assert_array_equal(MORansacSegmenter(config, seed=3).segment(cloud).labels,
                                  labels)


def test_tiny_clouds() -> None:
    segmenter = MORansacSegmenter(MORansacConfig(variant='fps-postprocess'))
    cloud, _ = box_scene(density=300.0)
    for count in (0, 2, 40):
        part = cloud.subset(np.arange(count))
        assert_valid(segmenter.segment(part), part)


# --- the learned variants, with random weights ----------------------------------------------


@pytest.mark.parametrize(('variant', 'use_rgb'), [('rgbd', True), ('depth', False)])
def test_random_dpc_runs_end_to_end(scene, tmp_path, variant: str, use_rgb: bool) -> None:
    cloud, _ = scene
    path = random_checkpoint(tmp_path / 'dpc.pt', use_rgb)
    config = MORansacConfig(variant=variant, weights_path=str(path), bf16=False)
    segmenter = MORansacSegmenter(config, seed=1)
    assert segmenter.name == {'rgbd': 'mo-ransac', 'depth': 'mo-ransac-depth'}[variant]
    segmentation = segmenter.segment(cloud)
    assert_valid(segmentation, cloud)
    assert segmentation.num_planes >= 1
    np.testing.assert_array_equal(segmenter.segment(cloud).labels, segmentation.labels)
    assert segmenter.last_stage_seconds['network'] > 0
    ablation = MORansacSegmenter(MORansacConfig(variant='fps-postprocess'), seed=1)
    assert not np.array_equal(ablation.segment(cloud).labels, segmentation.labels)  # votes count


def test_network_scope_sampling_and_padding(scene, tmp_path) -> None:
    cloud, _ = scene
    path = random_checkpoint(tmp_path / 'dpc.pt')
    for changes in ({'network_scope': 'cloud', 'torch_threads': 1}, {'max_network_points': 300},
                    {'network_scope': 'cloud', 'max_network_points': 1000}):
        segmenter = MORansacSegmenter(MORansacConfig(weights_path=path, **changes))
        threads = torch.get_num_threads()
        assert_valid(segmenter.segment(cloud), cloud)
        assert torch.get_num_threads() == threads  # restored
    small = cloud.subset(np.arange(0, len(cloud), 60))  # about 200 points: padded to 256
    segmenter = MORansacSegmenter(MORansacConfig(weights_path=path, min_cluster_points=5))
    assert_valid(segmenter.segment(small), small)


def test_points_left_out_of_the_network_pass_interpolate_their_neighbours(scene,
                                                                          tmp_path) -> None:
    # With max_network_points below the cloud's size, a sampled point keeps its own vote and
    # every other point's vote is a convex combination of its 3 nearest samples' votes.
    cloud, _ = scene
    path = random_checkpoint(tmp_path / 'dpc.pt')
    segmenter = MORansacSegmenter(MORansacConfig(weights_path=path, network_scope='cloud',
                                                 max_network_points=1000))
    features = cloud.features(True)
    network = segmenter._network
    votes = network.votes(features, np.random.default_rng(4))
    index = np.sort(np.random.default_rng(4).choice(len(features), 1000, replace=False))
    own = network.votes(features[index], np.random.default_rng(0))  # the same pass, whole
    np.testing.assert_allclose(votes[index], own, atol=1e-5)
    _, nearest = cKDTree(features[index, :3]).query(features[:, :3], k=3)
    low, high = own[nearest].min(axis=1), own[nearest].max(axis=1)
    assert np.all(votes >= low - 1e-6) and np.all(votes <= high + 1e-6)


def test_checkpoint_of_the_other_variant_is_rejected(tmp_path) -> None:
    path = random_checkpoint(tmp_path / 'depth.pt', use_rgb=False)
    with pytest.raises(ConfigError, match='6-D'):
        MORansacSegmenter(MORansacConfig(variant='rgbd', weights_path=path))


# --- weights missing or broken --------------------------------------------------------------


@pytest.mark.parametrize(('name', 'file'), [('mo-ransac', 'dpc_rgbd.pt'),
                                            ('mo-ransac-depth', 'dpc_depth.pt')])
def test_missing_weights_is_one_clear_line(tmp_path, monkeypatch, name: str,
                                           file: str) -> None:
    monkeypatch.setattr('moransac_core.inference.config.WEIGHTS_DIR', tmp_path)
    with pytest.raises(MethodUnavailableError) as error:
        make_segmenter(name)
    message = str(error.value)
    assert '\n' not in message and name in message and str(tmp_path / file) in message
    random_checkpoint(tmp_path / file, use_rgb=name == 'mo-ransac')  # shipped: it loads
    assert make_segmenter(name).name == name


def test_corrupt_weights_is_unavailable(tmp_path) -> None:
    path = tmp_path / 'dpc.pt'
    path.write_bytes(b'not a checkpoint')
    with pytest.raises(MethodUnavailableError, match='cannot use DPC weights') as error:
        MORansacSegmenter(MORansacConfig(weights_path=path))
    assert '\n' not in str(error.value)


def test_registry_names() -> None:
    assert {'mo-ransac', 'mo-ransac-depth', 'fps-postprocess', 'ransac', 'gc-ransac',
            'magsac', 'magsac++', 'ops', 'o3d-patches'} <= set(METHODS)
    with pytest.raises(ConfigError, match='unknown method'):
        make_segmenter('mo-ransac-rgb')


# --- stages and configuration ---------------------------------------------------------------


def test_fit_cluster_planes_finds_each_plane_and_its_inliers() -> None:
    rng = np.random.default_rng(0)
    floor = np.column_stack([rng.uniform(-0.2, 0.2, (400, 2)), np.full(400, 1.0)])
    wall = np.column_stack([np.full(300, 0.3), rng.uniform(-0.2, 0.2, (300, 2))])
    wall[:, 2] += 1.0
    clutter = rng.uniform(-0.2, 0.2, (40, 3)) + np.array([0, 0, 0.9])  # outliers of cluster 0
    xyz = np.concatenate([floor, clutter, wall, wall[:2]])
    xyz[:, 2] += rng.normal(0, 0.002, len(xyz))
    labels = np.repeat([0, 0, 1, 2], [400, 40, 300, 2])
    planes, inliers = fit_cluster_planes(xyz, labels, 4, 0.008, 50, 128, rng)
    np.testing.assert_allclose(np.abs(planes[0]), [0, 0, 1, 1], atol=0.01)
    np.testing.assert_allclose(np.abs(planes[1]), [1, 0, 0, 0.3], atol=0.01)
    assert not np.isfinite(planes[2:, 3]).any()  # two points; no points
    assert inliers[:400].mean() > 0.99 and inliers[400:440].mean() < 0.2
    assert not inliers[740:].any()


def test_fit_planes_by_label_matches_svd() -> None:
    rng = np.random.default_rng(0)
    xyz = rng.normal(size=(300, 3)) * [0.1, 0.1, 0.005] + [0, 0, 1]
    labels = rng.integers(-1, 3, 300)
    labels[:2] = 3  # two points: no plane
    planes = fit_planes_by_label(xyz, labels, 5)
    for k in range(3):
        np.testing.assert_allclose(planes[k], fit_plane_svd(xyz[labels == k]), atol=1e-9)
    assert not np.isfinite(planes[3:, 3]).any()  # two points, no points


def test_split_parts_is_seeded_and_follows_the_features(scene) -> None:
    cloud, truth = scene
    features = cloud.features()
    parts = split_parts(features, 3, 2000, 1, 0, np.random.default_rng(0))
    again = split_parts(features, 3, 2000, 1, 0, np.random.default_rng(0))
    np.testing.assert_array_equal(parts, again)
    assert parts.shape == (len(cloud),) and set(np.unique(parts)) == {0, 1, 2}
    # The box's front and side (red, normals unlike the table's) form a part of their own.
    sides = np.bincount(parts[truth >= 2], minlength=3)
    assert sides.max() > 0.95 * sides.sum()
    assert np.mean(parts[truth == 0] == sides.argmax()) < 0.01
    assert (split_parts(features[:2], 3, 2000, 1, 0, np.random.default_rng(0)) < 2).all()


@pytest.mark.parametrize(('changes', 'field'), [
    ({'variant': 'rgb'}, 'variant'),
    ({'num_parts': 0}, 'num_parts'),
    ({'seeds_per_part': 2.5}, 'seeds_per_part'),
    ({'max_network_points': 0}, 'max_network_points'),
    ({'network_scope': 'batch'}, 'network_scope'),
    ({'ransac_threshold_m': -0.01}, 'ransac_threshold_m'),
    ({'ransac_max_points': 2}, 'ransac_max_points'),
    ({'bf16': 'yes'}, 'bf16'),
    ({'torch_threads': 0}, 'torch_threads'),
    ({'merge': {'max_gap_m': 0.2}}, 'merge'),
])
def test_config_rejects_bad_values(changes: dict, field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        MORansacConfig(**changes)


def test_default_weights_paths() -> None:
    assert MORansacConfig().resolved_weights_path().name == 'dpc_rgbd.pt'
    assert MORansacConfig(variant='depth').resolved_weights_path().name == 'dpc_depth.pt'
    assert MORansacConfig(variant='fps-postprocess').resolved_weights_path() is None
    assert MORansacConfig(weights_path='/x/y.pt').resolved_weights_path() == Path('/x/y.pt')


# --- the shipped weights ----------------------------------------------------------------------


@pytest.mark.parametrize(('name', 'variant'), [('mo-ransac', 'rgbd'),
                                                ('mo-ransac-depth', 'depth')])
def test_shipped_weights_are_trained_and_segment_a_box(scene, name: str, variant: str) -> None:
    from moransac_core.model import load_checkpoint

    path = MORansacConfig(variant=variant).resolved_weights_path()
    assert path.is_file() and path.stat().st_size < 5_000_000  # small, in the repository
    model, dpc, extra = load_checkpoint(path)
    assert dpc.use_rgb == (variant == 'rgbd')
    assert extra['train']['step'] == extra['train']['total_steps'] > 0  # a finished run
    # Training moved the votes off their near-zero start (vote_init_scale).
    assert float(model.voting.norm.weight.abs().min()) > 10 * dpc.vote_init_scale
    cloud, truth = scene
    segmentation = make_segmenter(name).segment(cloud)
    assert_valid(segmentation, cloud)
    for face in range(len(FACES)):
        values, counts = np.unique(segmentation.labels[truth == face], return_counts=True)
        assert values[counts.argmax()] > 0 and counts.max() / counts.sum() >= 0.8, FACES[face]


def test_make_segmenter_takes_the_merge_device_and_weights_of_a_learned_method(
        tmp_path) -> None:
    from moransac_core.inference.merge import MergeConfig

    merge = MergeConfig(plane_distance_m=0.012, min_plane_fraction=0.7)
    segmenter = make_segmenter('fps-postprocess', merge=merge, device='cpu')
    assert segmenter.config.merge == merge and segmenter.config.device == 'cpu'
    assert make_segmenter('fps-postprocess').config.merge == MergeConfig()
    random_checkpoint(tmp_path / 'dpc.pt', use_rgb=False)
    depth = make_segmenter('mo-ransac-depth', weights=tmp_path / 'dpc.pt', merge=merge)
    assert depth.config.variant == 'depth' and depth.config.merge == merge
    assert str(depth.config.weights_path) == str(tmp_path / 'dpc.pt')
    # The baselines take none of it.
    assert make_segmenter('ransac', merge=merge, device='cpu').name == 'ransac'
