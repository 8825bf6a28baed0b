"""The classical baselines: each finds the planes of scenes with known planes, reproducibly."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from moransac_core.baselines import (
    BASELINE_METHODS,
    GcRansacConfig,
    IterativeConfig,
    MagsacConfig,
    MagsacPlusPlusConfig,
    O3dPatchesConfig,
    OpsConfig,
    RansacConfig,
    SearchConfig,
    default_config,
    make_baseline,
)
from moransac_core.baselines.gc_ransac import graph_cut_inliers, msac_scores, neighbour_edges
from moransac_core.baselines.iterative import connected_components_radius, iterative_segment
from moransac_core.baselines.magsac import marginalised_quality, marginalised_quality_naive
from moransac_core.baselines.magsac_pp import MagsacPlusPlusKernel, loss_function
from moransac_core.baselines.o3d_patches import assign_to_patches, refine_patch_plane
from moransac_core.baselines.ops import merge_coplanar
from moransac_core.errors import ConfigError
from moransac_core.geometry.cloud import Cloud, estimate_normals
from moransac_core.geometry.ransac import plane_from_three_points, plane_residuals
from moransac_core.inference.segmenter import Segmentation

Box = tuple[float, float, float, float, float]  # centre x, y; size x, y, z (metres)


def camera_from_world(position: np.ndarray) -> np.ndarray:
    """Rows: the camera axes (x right, y down, z forward) looking at the world origin."""
    forward = -position / np.linalg.norm(position)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    return np.stack([right, np.cross(forward, right), forward])


def box_scene(
    boxes: list[Box], num_points: int, seed: int, noise_m: float = 0.002,
) -> tuple[Cloud, np.ndarray, np.ndarray]:
    """
    Sample a 0.8 x 0.7 m table (z = 0) with boxes, seen from 0.8 m, 45 degrees down.

    Points are sampled uniformly by area on the table (minus the box footprints), the box tops
    and the box sides that face the camera, with Gaussian noise along each face normal.
    Normals are estimated from the points, as for real frames. Returns the cloud, the
    ground-truth face of every point and the faces' planes (F, 4) in the camera frame.
    """
    rng = np.random.default_rng(seed)
    eye = np.array([0.3, -0.45, 0.55])
    R = camera_from_world(eye)
    faces = [((-0.4, -0.35, 0.0), (0.8, 0, 0), (0, 0.7, 0), (0, 0, 1.0))]
    for cx, cy, sx, sy, sz in boxes:
        x0, y0 = cx - sx / 2, cy - sy / 2
        faces.append(((x0, y0, sz), (sx, 0, 0), (0, sy, 0), (0, 0, 1.0)))
        for origin, u, v, normal in [
                ((x0, y0, 0), (sx, 0, 0), (0, 0, sz), (0, -1.0, 0)),
                ((x0, y0, 0), (0, sy, 0), (0, 0, sz), (-1.0, 0, 0)),
                ((x0 + sx, y0, 0), (0, sy, 0), (0, 0, sz), (1.0, 0, 0))]:
            centre = np.add(origin, np.add(u, v) / 2)
            if np.dot(normal, eye - centre) > 0.1 * np.linalg.norm(eye - centre):
                faces.append((origin, u, v, normal))
    areas = np.array([np.linalg.norm(np.cross(u, v)) for _, u, v, _ in faces])
    pieces, owners = [], []
    for k, (origin, u, v, normal) in enumerate(faces):
        a, b = rng.random((2, int(2 * num_points * areas[k] / areas.sum())))
        p = np.asarray(origin) + a[:, None] * np.asarray(u) + b[:, None] * np.asarray(v)
        if k == 0:
            for cx, cy, sx, sy, _ in boxes:
                p = p[~((abs(p[:, 0] - cx) < sx / 2) & (abs(p[:, 1] - cy) < sy / 2))]
        pieces.append(p + noise_m * rng.standard_normal((len(p), 1)) * np.asarray(normal))
        owners.append(np.full(len(p), k))
    world, owner = np.concatenate(pieces), np.concatenate(owners)
    pick = rng.permutation(len(world))[:num_points]
    xyz = ((world[pick] - eye) @ R.T).astype(np.float32)
    planes = []
    for origin, _, _, normal in faces:
        n = R @ np.asarray(normal)
        d = -n @ (R @ (np.asarray(origin) - eye))
        planes.append(np.append(n, d) * (1 if d >= 0 else -1))
    cloud = Cloud(xyz, np.full_like(xyz, 0.5), estimate_normals(xyz), np.arange(len(xyz)),
                  (1, len(xyz)))
    return cloud, owner[pick], np.array(planes)


BIG_BOX: list[Box] = [(0.0, 0.05, 0.32, 0.28, 0.3)]
TWIN_BOXES: list[Box] = [(-0.15, 0.05, 0.18, 0.2, 0.16), (0.15, 0.05, 0.18, 0.2, 0.16)]


Scene = tuple[Cloud, np.ndarray, np.ndarray, np.ndarray]  # cloud, truth, planes, interior


@pytest.fixture(scope='module')
def big_box_scene() -> Scene:
    """Return the table and a box showing top, front and right side: four known planes."""
    cloud, truth, planes = box_scene(BIG_BOX, 20000, seed=1)
    return cloud, truth, planes, interior_mask(cloud, truth)


@pytest.fixture(scope='module')
def twin_box_scene() -> Scene:
    """Two equal boxes 12 cm apart: their tops are coplanar but separate."""
    cloud, truth, planes = box_scene(TWIN_BOXES, 20000, seed=2)
    return cloud, truth, planes, interior_mask(cloud, truth)


@pytest.fixture(scope='module')
def segmentations(
    big_box_scene: Scene, twin_box_scene: Scene,
) -> dict[str, tuple[Segmentation, Segmentation]]:
    """Every method's result on both scenes, computed once."""
    return {name: (make_baseline(name).segment(big_box_scene[0]),
                   make_baseline(name).segment(twin_box_scene[0]))
            for name in BASELINE_METHODS}


EDGE_M = 0.02
"""
Points this close to another face are ambiguous.

Every method that extracts planes with a distance band gives them to whichever of the two
planes it extracts first.
"""


def interior_mask(cloud: Cloud, truth: np.ndarray) -> np.ndarray:
    """Points farther than EDGE_M from every point of another face."""
    interior = np.ones(len(truth), bool)
    for face in np.unique(truth):
        mine = truth == face
        gap, _ = cKDTree(cloud.xyz[~mine]).query(cloud.xyz[mine], k=1)
        interior[mine] = gap > EDGE_M
    return interior


def dominant_label(
    labels: np.ndarray, truth: np.ndarray, face: int, interior: np.ndarray,
) -> tuple[int, float]:
    """Return the label holding most interior points of ``face``, and that fraction."""
    mine = (truth == face) & interior
    counts = np.bincount(labels[mine])
    counts[0] = 0  # unassigned does not count
    return int(np.argmax(counts)), float(counts.max() / mine.sum())


def test_registry_names_and_errors() -> None:
    assert BASELINE_METHODS == ('ransac', 'gc-ransac', 'magsac', 'magsac++', 'ops',
                                'o3d-patches')
    for name in BASELINE_METHODS:
        assert make_baseline(name).name == name
        assert make_baseline(name, default_config(name), seed=3).name == name
    with pytest.raises(ConfigError, match='unknown baseline'):
        make_baseline('lo-ransac')
    with pytest.raises(ConfigError, match='MagsacConfig'):
        make_baseline('magsac', RansacConfig())
    with pytest.raises(ConfigError, match='seed'):
        make_baseline('ransac', seed=-1)


@pytest.mark.parametrize(('config_type', 'field', 'value'), [
    (IterativeConfig, 'component_radius_m', 0.0),
    (IterativeConfig, 'min_plane_points', 2),
    (IterativeConfig, 'max_planes', 1.5),
    (SearchConfig, 'confidence', 1.0),
    (SearchConfig, 'max_iterations', 10),  # below min_iterations
    (RansacConfig, 'distance_threshold_m', -0.01),
    (RansacConfig, 'ransac_n', 2),
    (GcRansacConfig, 'spatial_coherence_weight', 1.0),
    (GcRansacConfig, 'neighbourhood_radius_m', float('nan')),
    (MagsacConfig, 'reference_threshold_m', 0.05),  # above maximum_threshold_m
    (MagsacPlusPlusConfig, 'residual_dof', 1),
    (MagsacPlusPlusConfig, 'irls_iterations', True),
    (OpsConfig, 'angle_threshold_deg', 90.0),
    (OpsConfig, 'sample_fraction', 0.0),
    (O3dPatchesConfig, 'outlier_ratio', 1.5),
])
def test_config_validation_rejects_bad_values(
    config_type: type, field: str, value: object,
) -> None:
    with pytest.raises(ConfigError, match=field):
        config_type(**{field: value})


def test_configs_are_frozen_with_units_in_names() -> None:
    config = GcRansacConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.distance_threshold_m = 0.1  # type: ignore[misc]
    assert math.isclose(MagsacPlusPlusConfig(residual_dof=4).sigma_quantile, 3.64, abs_tol=0.01)
    for name in BASELINE_METHODS:
        for f in dataclasses.fields(default_config(name)):
            if 'threshold' in f.name or 'radius' in f.name or 'margin' in f.name:
                assert f.name.endswith(('_m', '_deg', 'weight')), f.name


@pytest.mark.parametrize('name', BASELINE_METHODS)
def test_recovers_the_four_planes_of_a_box_on_a_table(
    name: str, big_box_scene: Scene, segmentations: dict,
) -> None:
    _, truth, planes, interior = big_box_scene
    seg = segmentations[name][0]
    assert seg.labels.dtype == np.int32 and seg.planes.shape == (seg.num_planes, 4)
    assert seg.num_planes == 4
    found = set()
    for face in range(4):
        label, fraction = dominant_label(seg.labels, truth, face, interior)
        assert fraction >= 0.9, (face, fraction)
        normal = seg.planes[label - 1, :3]
        angle = math.degrees(math.acos(min(1.0, abs(float(normal @ planes[face, :3])))))
        assert angle < 3.0, (face, angle)
        found.add(label)
    assert len(found) == 4  # one label per face
    np.testing.assert_allclose(np.linalg.norm(seg.planes[:, :3], axis=1), 1.0)
    assert (seg.planes[:, 3] >= 0).all()  # normals face the camera


@pytest.mark.parametrize('name', BASELINE_METHODS)
def test_coplanar_separate_box_tops_become_two_instances(
    name: str, twin_box_scene: Scene, segmentations: dict,
) -> None:
    _, truth, planes, interior = twin_box_scene
    tops = [f for f in range(1, len(planes)) if abs(float(planes[f, :3] @ planes[0, :3])) > 0.999]
    assert len(tops) == 2
    (label_a, fraction_a), (label_b, fraction_b) = (
        dominant_label(segmentations[name][1].labels, truth, f, interior) for f in tops)
    assert fraction_a >= 0.9 and fraction_b >= 0.9
    assert label_a != label_b


@pytest.mark.parametrize('name', BASELINE_METHODS)
def test_same_seed_gives_the_same_labels(
    name: str, twin_box_scene: Scene, segmentations: dict,
) -> None:
    again = make_baseline(name).segment(twin_box_scene[0])
    first = segmentations[name][1]
    np.testing.assert_array_equal(again.labels, first.labels)
    np.testing.assert_array_equal(again.planes, first.planes)


@pytest.mark.parametrize('name', BASELINE_METHODS)
@pytest.mark.parametrize('size', [0, 1, 2, 5, 40])
def test_empty_and_tiny_clouds_give_no_planes(name: str, size: int) -> None:
    rng = np.random.default_rng(size)
    xyz = rng.uniform(-0.1, 0.1, (size, 3)).astype(np.float32) + np.float32([0, 0, 1])
    normals = np.tile(np.float32([0, 0, -1]), (size, 1))
    cloud = Cloud(xyz, np.zeros_like(xyz), normals, np.arange(size), (1, max(size, 1)))
    seg = make_baseline(name).segment(cloud)
    assert seg.labels.shape == (size,) and seg.labels.dtype == np.int32
    assert not seg.labels.any()
    assert seg.planes.shape == (0, 4)


def test_connected_components_split_at_the_radius() -> None:
    line = np.zeros((6, 3))
    line[:, 0] = [0.0, 0.01, 0.02, 0.05, 0.06, 0.2]
    labels = connected_components_radius(line, 0.015)
    assert labels[0] == labels[1] == labels[2]
    assert labels[3] == labels[4] != labels[0]
    assert len(set(labels.tolist())) == 3


def test_msac_scores_by_hand() -> None:
    points = np.array([[0, 0, 0.0], [0, 0, 0.005], [0, 0, 0.02]])
    plane = np.array([[0, 0, 1.0, 0.0]])
    scores, support = msac_scores(points, plane, 0.01)
    np.testing.assert_allclose(scores, [1.0 + 0.75])
    assert support.tolist() == [2]


def _energy(labels: np.ndarray, e: np.ndarray, edges: np.ndarray, lam: float) -> float:
    """GC-RANSAC's energy of a labelling (1 = inlier), written out term by term."""
    unary = np.where(labels == 1, np.where(e <= 1, 0.0, e), np.where(e <= 1, 1 - e, 0.0))
    total = (1 - lam) * unary.sum()
    clipped = np.minimum(e, 1.0)
    for p, q in edges:
        if labels[p] != labels[q]:
            total += lam
        elif labels[p] == 0:
            total += lam * 0.5 * (clipped[p] + clipped[q])
    return float(total)


@pytest.mark.parametrize('lam', [0.0, 0.3, 0.8])
def test_graph_cut_labelling_is_the_exact_energy_minimum(lam: float) -> None:
    rng = np.random.default_rng(7)
    points = np.c_[rng.uniform(0, 0.03, (11, 2)), rng.normal(0, 0.008, 11)]
    plane = np.array([0.0, 0.0, 1.0, 0.0])
    tau = 0.01
    edges = neighbour_edges(points, 0.015, 4)
    assert len(edges) > 5
    cut = graph_cut_inliers(points, edges, plane, tau, lam).astype(int)
    e = plane_residuals(points, plane)[0] ** 2 / tau ** 2
    best = min(_energy(np.array([(k >> i) & 1 for i in range(11)]), e, edges, lam)
               for k in range(2 ** 11))
    assert math.isclose(_energy(cut, e, edges, lam), best, rel_tol=1e-9, abs_tol=1e-12)
    if lam == 0.0:
        np.testing.assert_array_equal(cut, (e <= 1).astype(int))


def test_magsac_quality_matches_the_reference_loops() -> None:
    rng = np.random.default_rng(8)
    points = np.c_[rng.uniform(-0.2, 0.2, (80, 2)), rng.normal(0, 0.005, 80)]
    planes = plane_from_three_points(points[rng.integers(0, 80, (6, 3))])
    np.testing.assert_allclose(marginalised_quality(points, planes, 0.012, 10),
                               marginalised_quality_naive(points, planes, 0.012, 10),
                               rtol=1e-9)


def test_magsac_plus_plus_kernel_is_continuous_and_decreasing() -> None:
    config = MagsacPlusPlusConfig()
    kernel = MagsacPlusPlusKernel.create(config.residual_dof, config.sigma_quantile,
                                         config.maximum_threshold_m)
    residual = np.linspace(0.0, 1.2 * config.maximum_threshold_m, 500)
    weights, losses = kernel.weights(residual), kernel.losses(residual)
    assert (np.diff(weights) <= 1e-12).all() and weights[0] > 0
    assert (weights[residual >= config.maximum_threshold_m] == 0).all()
    assert (np.diff(losses) >= -1e-12).all()
    k, sigma = config.sigma_quantile, kernel.sigma_max_m
    below = loss_function(np.array([k * k / 2 - 1e-9]), config.residual_dof, k, sigma)
    beyond = loss_function(np.array([k * k / 2 + 1.0]), config.residual_dof, k, sigma)
    np.testing.assert_allclose(below, beyond, rtol=1e-6)  # the loss saturates continuously
    # For ν = 3 the weight is proportional to exp(-x) - exp(-k² / 2).
    x = residual[:50] ** 2 / (2 * sigma ** 2)
    expected = np.exp(-x) - np.exp(-k * k / 2)
    np.testing.assert_allclose(weights[:50] / weights[0], expected / expected[0], atol=2e-3)


def test_patch_assignment_prefers_the_nearest_plane_inside_the_box() -> None:
    xyz = np.array([[0, 0, 0.001], [0, 0, 0.009], [0.5, 0, 0.0], [0.0, 0.0, 0.05]])
    centres = np.array([[0, 0, 0.0], [0, 0, 0.01]])
    planes = np.array([[0, 0, 1.0, 0.0], [0, 0, 1.0, -0.01]])
    rotations = np.stack([np.eye(3), np.eye(3)])
    extents = np.array([[0.2, 0.2, 0.01], [0.2, 0.2, 0.01]])
    patch = assign_to_patches(xyz, planes, centres, rotations, extents, 0.008, 0.01)
    assert patch.tolist() == [0, 1, -1, -1]


def test_patch_plane_refinement_recovers_an_offset_plane() -> None:
    rng = np.random.default_rng(9)
    xyz = np.c_[rng.uniform(-0.2, 0.2, (500, 2)), rng.normal(0.0, 0.002, 500)]
    normals = np.tile([0.0, 0.0, 1.0], (500, 1))
    # A box like Open3D's for a holed, tilted surface: 2 cm off the points, 1 degree tilted.
    tilt = math.radians(1.0)
    rotation = np.array([[1, 0, 0], [0, math.cos(tilt), math.sin(tilt)],
                         [0, -math.sin(tilt), math.cos(tilt)]]).T
    plane = refine_patch_plane(xyz, normals, np.array([0, 0, 0.02]), rotation,
                               np.array([0.4, 0.4, 0.007]), O3dPatchesConfig())
    assert abs(plane[3]) < 0.001 and abs(plane[2]) > 0.9999


def test_iterative_protocol_returns_tilted_strips_to_the_pool() -> None:
    # A wall (x = 0) and a shelf (z = 0.1, beside it). The first fit is the shelf's plane,
    # whose band also cuts a strip out of the wall: that strip must stay with the wall.
    rng = np.random.default_rng(10)
    wall = np.c_[0.001 * rng.standard_normal(6000), rng.uniform(0, 0.3, (6000, 2))]
    shelf = np.c_[rng.uniform(0.05, 0.35, 3000), rng.uniform(0, 0.3, 3000), np.full(3000, 0.1)]
    xyz = np.concatenate([wall, shelf])
    scripted = iter([np.array([0, 0, 1.0, -0.1]), np.array([1.0, 0, 0, 0])])

    def fit(index: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        plane = next(scripted, np.array([0, 0, 0, np.inf]))
        return plane, plane_residuals(xyz[index], plane)[0] < 0.01

    seg = iterative_segment(xyz, fit, IterativeConfig(max_consecutive_failures=1),
                            np.random.default_rng(0))
    assert seg.num_planes == 2
    assert (seg.labels[:6000] == seg.labels[0]).all()  # the whole wall, strip included
    assert (seg.labels[6000:] == seg.labels[6000]).all() and seg.labels[0] != seg.labels[6000]
    np.testing.assert_allclose(np.abs(seg.planes[seg.labels[0] - 1, :3]), [1, 0, 0], atol=1e-3)


def test_ops_merge_joins_adjacent_coplanar_planes_only() -> None:
    rng = np.random.default_rng(11)
    a = np.c_[rng.uniform(0.0, 0.2, (400, 2)), np.full(400, 1.0)]
    b = np.c_[rng.uniform(0.205, 0.4, (400, 1)), rng.uniform(0, 0.2, (400, 1)), np.full(400, 1.0)]
    far = np.c_[rng.uniform(0.8, 1.0, (400, 2)), np.full(400, 1.0)]
    xyz = np.concatenate([a, b, far])
    labels = np.repeat(np.arange(1, 4, dtype=np.int32), 400)
    plane = np.array([0, 0, -1.0, 1.0])
    merged = merge_coplanar(xyz, Segmentation(labels, np.tile(plane, (3, 1))), OpsConfig())
    assert merged.num_planes == 2
    assert (merged.labels[:800] == merged.labels[0]).all()
    assert merged.labels[800] != merged.labels[0]
