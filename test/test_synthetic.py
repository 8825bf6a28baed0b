"""Behaviour of the synthetic tabletop generator: determinism, ground truth, sensor, layout."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('open3d')

from moransac_core.errors import ConfigError
from moransac_core.geometry.cloud import backproject
from moransac_core.geometry.planes import fit_plane_svd, point_plane_distance
from moransac_core.io.frames import Frame, load_frame
from moransac_core.synthetic import (
    CURVED_LABEL_OFFSET,
    Scene,
    SceneObject,
    SyntheticConfig,
    generate_frame,
    generate_scene,
    intrinsics,
    is_curved_label,
    render_frame,
    series_scene,
    write_synthetic,
)
from moransac_core.synthetic.camera import camera_tilt_deg
from moransac_core.synthetic.meshes import object_mesh
from moransac_core.synthetic.obb import obb_overlaps
from moransac_core.synthetic.poses import transform_points
from moransac_core.synthetic.sensor import (
    apply_depth_sensor,
    depth_edges,
    incidence_cosine,
    stereo_visible,
)

RowsFrame = tuple[Scene, np.ndarray, Frame]
MixedPair = tuple[Scene, np.ndarray, Frame, Frame]  # scene, T_world_cam, exact, sensor model

CLEAN = SyntheticConfig(sensor_noise=False)
SMALL = SyntheticConfig(image_width_px=160, image_height_px=120, fx_px=153.75, fy_px=153.75,
                        cx_px=80.0, cy_px=60.0)


def _pixels(mask: np.ndarray) -> np.ndarray:
    return np.flatnonzero(mask.ravel())


def _first_index(seed: int, config: SyntheticConfig, wanted: Callable[[Scene], bool]) -> int:
    """First series index whose scene satisfies ``wanted`` (deterministic)."""
    for index in range(40):
        if wanted(series_scene(seed, index, config)[0]):
            return index
    raise AssertionError('no scene in the first 40 indices has the wanted property')


def _has_curved(scene: Scene) -> bool:
    return sum(o.kind in ('cylinder', 'mug', 'bowl') for o in scene.objects) >= 2


@pytest.fixture(scope='module')
def rows_clean() -> RowsFrame:
    config = replace(CLEAN, kind='rows')
    scene, T = series_scene(3, 1, config)
    return scene, T, generate_frame(3, 1, config)


@pytest.fixture(scope='module')
def mixed_pair() -> MixedPair:
    """A mixed scene with curved objects, rendered exact and with the sensor model."""
    config = SyntheticConfig(kind='mixed')
    index = _first_index(11, config, _has_curved)
    scene, T = series_scene(11, index, config)
    noisy = generate_frame(11, index, config)
    clean = generate_frame(11, index, replace(config, sensor_noise=False))
    return scene, T, clean, noisy


# ---------------------------------------------------------------- configuration, determinism


@pytest.mark.parametrize('bad', [
    {'kind': 'crowded'}, {'image_width_px': 0}, {'noise_base_m': -0.001},
    {'edge_hole_probability': 1.5}, {'camera_tilt_deg_min': 50.0, 'camera_tilt_deg_max': 30.0},
    {'grazing_hole_start_deg': 88.0, 'grazing_hole_full_deg': 80.0}, {'sensor_noise': 'yes'},
    {'depth_min_m': 5.0}, {'cx_px': 900.0},
])
def test_config_rejects_bad_values(bad: dict) -> None:
    with pytest.raises(ConfigError):
        SyntheticConfig(**bad)


def test_same_seed_and_index_give_identical_arrays() -> None:
    a, b = generate_frame(5, 3, SMALL), generate_frame(5, 3, SMALL)
    for key in ('rgb', 'depth_m', 'K', 'labels', 'objects', 'normals'):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    assert a.name == b.name == 'synth_0005_00003'


def test_different_index_or_seed_gives_different_frames() -> None:
    base = generate_frame(5, 3, SMALL)
    for other in (generate_frame(5, 4, SMALL), generate_frame(6, 3, SMALL)):
        assert not np.array_equal(base.depth_m, other.depth_m)
        assert not np.array_equal(base.rgb, other.rgb)


def test_sensor_switch_changes_depth_only(mixed_pair: MixedPair) -> None:
    _, _, clean, noisy = mixed_pair
    np.testing.assert_array_equal(clean.rgb, noisy.rgb)
    np.testing.assert_array_equal(clean.objects, noisy.objects)
    keep = noisy.labels != -1
    np.testing.assert_array_equal(clean.labels[keep], noisy.labels[keep])
    assert not np.array_equal(clean.depth_m, noisy.depth_m)


# ---------------------------------------------------------------- ground truth geometry


def test_planar_labels_fit_a_plane_within_1mm(rows_clean: RowsFrame) -> None:
    _, _, frame = rows_clean
    tested = 0
    for label in np.unique(frame.labels):
        if label <= 0 or is_curved_label(label):
            continue
        index = _pixels((frame.labels == label) & (frame.depth_m > 0))
        if len(index) < 30:
            continue
        points = backproject(frame.depth_m, frame.K, index)
        plane = fit_plane_svd(points)
        assert point_plane_distance(points, plane).max() < 1e-3, f'label {label}'
        tested += 1
    assert tested >= 10


def test_gt_normals_are_plane_normals_facing_the_camera(rows_clean: RowsFrame) -> None:
    _, _, frame = rows_clean
    for label in np.unique(frame.labels):
        index = _pixels(frame.labels == label)
        if label <= 0 or is_curved_label(label) or len(index) < 100:
            continue
        points = backproject(frame.depth_m, frame.K, index)
        normals = frame.normals.reshape(-1, 3)[index]
        assert np.all(np.einsum('nc,nc->n', normals, points) < 0), f'label {label} faces away'
        cosine = normals @ fit_plane_svd(points)[:3]
        assert cosine.min() > np.cos(np.deg2rad(1.0)), f'label {label}'


def test_every_gt_normal_is_unit_and_faces_the_camera(mixed_pair: MixedPair) -> None:
    _, _, clean, _ = mixed_pair
    index = _pixels(clean.depth_m > 0)
    normals = clean.normals.reshape(-1, 3)[index]
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-4)
    points = backproject(clean.depth_m, clean.K, index)
    assert np.all(np.einsum('nc,nc->n', normals, points) <= 1e-7)
    assert not clean.normals[clean.depth_m == 0].any()


def test_curved_labels_do_not_fit_a_plane(mixed_pair: MixedPair) -> None:
    _, _, clean, _ = mixed_pair
    tested = 0
    for label in np.unique(clean.labels[clean.labels > CURVED_LABEL_OFFSET]):
        index = _pixels(clean.labels == label)
        if len(index) < 400:
            continue
        points = backproject(clean.depth_m, clean.K, index)
        residual = point_plane_distance(points, fit_plane_svd(points))
        assert residual.max() > 3e-3, f'curved label {label} is flat'
        tested += 1
    assert tested >= 1


def test_table_top_is_world_z0(mixed_pair: MixedPair) -> None:
    scene, T_world_cam, clean, _ = mixed_pair
    table_top = scene.surroundings[0].segment_labels[4]
    index = _pixels(clean.labels == table_top)
    world = transform_points(T_world_cam, backproject(clean.depth_m, clean.K, index))
    assert len(index) > 1000
    assert np.abs(world[:, 2]).max() < 2e-4


def test_row_tops_have_distinct_labels_but_one_plane(rows_clean: RowsFrame) -> None:
    scene, _, frame = rows_clean
    groups = {o.group_id for o in scene.objects if o.group_id}
    checked = 0
    for group in groups:
        boxes = [o for o in scene.objects if o.group_id == group]
        tops = [b.segment_labels[4] for b in boxes]
        assert len(set(tops)) == len(tops)
        heights = {round(b.T_world_obj[2, 3] + b.size_m[2], 9) for b in boxes}
        assert len(heights) == 1
        visible = [t for t in tops if np.count_nonzero(frame.labels == t) > 80]
        clouds = [backproject(frame.depth_m, frame.K, _pixels(frame.labels == t))
                  for t in visible]
        for a in range(len(clouds) - 1):
            # the neighbour's top lies on this top's plane, far inside the 1 mm sensor noise
            plane = fit_plane_svd(clouds[a])
            assert point_plane_distance(clouds[a + 1], plane).max() < 2e-4
            checked += 1
    assert checked >= 2
    gaps = _row_gaps_m(scene)
    assert gaps and min(gaps) >= 0.001 - 1e-9 and max(gaps) <= 0.004 + 1e-9


def _row_gaps_m(scene: Scene) -> list[float]:
    """Clearance from each row box to its nearest face-to-face neighbour on every side."""
    gaps = []
    for group in {o.group_id for o in scene.objects if o.group_id}:
        boxes = [o for o in scene.objects if o.group_id == group]
        R = boxes[0].T_world_obj[:3, :3]
        for a in boxes:
            nearest: dict[tuple[int, bool], float] = {}
            for b in boxes:
                offset = R.T @ (b.T_world_obj[:3, 3] - a.T_world_obj[:3, 3])
                apart = np.abs(offset[:2]) - (np.array(a.size_m) + np.array(b.size_m))[:2] / 2
                axis = int(np.argmax(apart))
                if b is not a and apart[axis] > 0 and apart[1 - axis] < 0:  # face to face
                    side = (axis, bool(offset[axis] > 0))
                    nearest[side] = min(nearest.get(side, np.inf), float(apart[axis]))
            gaps.extend(nearest.values())
    return gaps


def test_labels_and_objects_are_consistent(mixed_pair: MixedPair) -> None:
    scene, _, clean, noisy = mixed_pair
    segments = scene.segments()
    owner = {s.label: s.object_id for s in segments}
    assert len(owner) == len(segments), 'a label is used twice'
    for s in segments:
        assert s.curved == bool(is_curved_label(s.label))
    surroundings = {label for o in scene.surroundings for label in o.segment_labels}
    for frame in (clean, noisy):
        for label in np.unique(frame.labels[frame.labels > 0]):
            ids = np.unique(frame.objects[frame.labels == label])
            assert ids.tolist() == [owner[label]], f'label {label} spans objects {ids}'
            assert (owner[label] == 0) == (label in surroundings)
    assert np.all(clean.objects[clean.labels == 0] == 0)


def test_render_rejects_bad_camera() -> None:
    scene = generate_scene(np.random.default_rng(0), SMALL, kind='sparse')
    with pytest.raises(ValueError):
        render_frame(scene, np.eye(3), intrinsics(SMALL), np.random.default_rng(0), SMALL)
    with pytest.raises(ValueError):
        render_frame(scene, np.diag([1.0, 1.0, -1.0, 1.0]), intrinsics(SMALL),
                     np.random.default_rng(0), SMALL)


def test_pixels_without_a_hit_are_zero() -> None:
    scene = generate_scene(np.random.default_rng(0), SMALL, kind='sparse')
    T_sky = np.eye(4)  # optical axis along world +z: straight up
    T_sky[:3, 3] = [0.0, 0.0, 0.5]
    frame = render_frame(scene, T_sky, intrinsics(SMALL), np.random.default_rng(1), SMALL)
    assert not frame.depth_m.any() and not frame.labels.any() and not frame.objects.any()
    assert not frame.normals.any()


# ---------------------------------------------------------------- sensor model


def test_depth_noise_grows_with_depth() -> None:
    shape = (120, 160)
    K = intrinsics(SMALL)
    facing = np.ones(shape, np.float32)  # a wall square to the optical axis
    stds = []
    for z in (0.45, 0.9):
        depth = np.full(shape, z, np.float32)
        noisy, flying = apply_depth_sensor(depth, facing, K, np.random.default_rng(2), SMALL)
        valid = noisy > 0
        assert valid.mean() > 0.95 and not flying.any()
        np.testing.assert_allclose(noisy[valid] * 1000, np.round(noisy[valid] * 1000), atol=1e-3)
        stds.append(float(np.std(noisy[valid] - z)))
    expected = [0.001 + 0.0019 * max(z - 0.4, 0.0) ** 2 for z in (0.45, 0.9)]
    np.testing.assert_allclose(stds, expected, rtol=0.25)
    assert stds[1] > 1.25 * stds[0]


def test_stereo_shadow_is_a_band_left_of_the_foreground() -> None:
    depth = np.full((40, 200), 0.5, np.float32)
    depth[10:30, 100:140] = 0.3
    visible = stereo_visible(depth, 615.0, 0.05)
    band = 615.0 * 0.05 * (1 / 0.3 - 1 / 0.5)  # disparity difference, 41 px
    hidden_cols = np.flatnonzero(~visible[20])
    assert hidden_cols.max() == 99
    assert abs(len(hidden_cols) - band) <= 2
    assert visible[:10].all() and visible[20, 100:].all()


def test_holes_at_grazing_pixels_and_depth_edges(mixed_pair: MixedPair) -> None:
    _, _, clean, noisy = mixed_pair
    incidence = np.degrees(np.arccos(incidence_cosine(clean.normals, clean.K)))
    hit = clean.depth_m > 0
    edges = depth_edges(clean.depth_m, clean.K[0, 0], 0.05, 0.75)
    hole = hit & (noisy.depth_m == 0)
    grazing = hit & (incidence > 82) & ~edges
    frontal = hit & (incidence < 40) & ~edges & (clean.depth_m < 2.0)
    assert grazing.sum() > 50 and edges.sum() > 500
    assert hole[grazing].mean() > 0.6
    assert hole[edges].mean() > 0.3
    assert hole[frontal].mean() < 0.1


def test_flying_pixels_lie_between_the_surfaces(mixed_pair: MixedPair) -> None:
    _, _, clean, noisy = mixed_pair
    flying = np.argwhere(noisy.labels == -1)
    assert len(flying) > 50
    padded = np.pad(clean.depth_m, 1, mode='edge')
    lo, hi = np.inf * np.ones(len(flying)), np.zeros(len(flying))
    for dv in (0, 1, 2):
        for du in (0, 1, 2):
            around = padded[flying[:, 0] + dv, flying[:, 1] + du]
            around = np.where(around > 0, around, np.nan)
            lo, hi = np.fmin(lo, around), np.fmax(hi, around)
    depth = noisy.depth_m[flying[:, 0], flying[:, 1]]
    margin = 0.005
    assert np.all((depth > lo - margin) & (depth < hi + margin))
    assert np.median(hi - lo) > 0.01  # they sit on real depth jumps


# ---------------------------------------------------------------- series and layout


def test_half_of_a_series_is_dense_close_clutter() -> None:
    n = 8
    scenes = [series_scene(9, i, SMALL) for i in range(n)]
    dense = [i for i, (s, _) in enumerate(scenes) if s.kind == 'dense']
    assert dense == list(range(0, n, 2))
    for i, (scene, T) in enumerate(scenes):
        tilt = camera_tilt_deg(T)
        assert 20.0 - 1e-6 <= tilt <= 60.0 + 1e-6
        along_axis = T[2, 3] / -T[2, 2]  # eye to the table plane along the optical axis
        lo, hi = (0.35, 0.56) if i in dense else (0.45, 0.96)
        assert lo - 1e-6 <= along_axis <= hi, (i, scene.kind, along_axis)
        if i in dense:
            assert len(scene.objects) >= 12
            assert any(o.group_id for o in scene.objects), 'dense scenes hold a row of boxes'
    table = []
    for scene, T in scenes:
        frame = render_frame(scene, T, intrinsics(SMALL), np.random.default_rng(0), SMALL)
        table.append(np.mean(frame.objects == 0))
    dense_sizes = [np.median([max(o.size_m) for o in scenes[i][0].objects]) for i in dense]
    other_sizes = [np.median([max(o.size_m) for o in scenes[i][0].objects])
                   for i in range(1, n, 2)]
    assert np.mean(dense_sizes) < np.mean(other_sizes)
    assert np.mean(table[0::2]) < np.mean(table[1::2]) - 0.1


def _solid_points(obj: SceneObject, rng: np.random.Generator, n: int = 400) -> np.ndarray:
    """Points inside the object's solid (boxes, cylinders) or on its surface, world frame."""
    if obj.kind == 'box':
        half = np.array(obj.size_m) / 2 - 5e-4
        local = rng.uniform(-1, 1, (n, 3)) * half + np.array([0, 0, obj.size_m[2] / 2])
    elif obj.kind == 'cylinder':
        r = np.sqrt(rng.uniform(0, 1, n)) * (obj.size_m[0] - 5e-4)
        a = rng.uniform(0, 2 * np.pi, n)
        local = np.stack([r * np.cos(a), r * np.sin(a),
                          rng.uniform(5e-4, obj.size_m[1] - 5e-4, n)], 1)
    else:
        local = object_mesh(obj, 32).vertices
        local = local[(local[:, 2] > 5e-4) & (local[:, 2] < obj.size_m[1] - 5e-4)]
    return transform_points(obj.T_world_obj, local)


def _inside(obj: SceneObject, points: np.ndarray) -> np.ndarray:
    """Points strictly inside the object's solid (bowls and mugs: their bounding cylinder)."""
    local = transform_points(np.linalg.inv(obj.T_world_obj), points)
    if obj.kind == 'box':
        half = np.array(obj.size_m) / 2
        return np.all(np.abs(local - [0, 0, half[2]]) < half, axis=1)
    radius, height = obj.size_m[0], obj.size_m[1]
    return (np.hypot(local[:, 0], local[:, 1]) < radius) & (local[:, 2] > 0) & (
        local[:, 2] < height)


@pytest.mark.parametrize('kind', ['sparse', 'mixed', 'dense', 'rows'])
def test_objects_rest_without_interpenetration(kind: str) -> None:
    rng = np.random.default_rng(4)
    stacked = leaning = 0
    for seed in range(3):
        scene = generate_scene(np.random.default_rng([seed, 77]), SMALL, kind=kind)
        solids = {o.object_id: _solid_points(o, rng) for o in scene.objects}
        for obj in scene.objects:
            assert object_mesh(obj, 32).vertices.shape[0] > 0
            lowest = transform_points(obj.T_world_obj, object_mesh(obj, 32).vertices)[:, 2].min()
            assert lowest > -1e-6, f'{obj.kind} {obj.object_id} is below the table'
            for other in scene.objects:
                if other is not obj:
                    assert not _inside(other, solids[obj.object_id]).any(), (
                        f'{kind}: object {obj.object_id} penetrates {other.object_id}')
            if obj.placement == 'stacked':
                stacked += 1
                support = scene.get(obj.support_id)
                top = support.T_world_obj[2, 3] + support.size_m[2]
                assert abs(lowest - top) < 1e-6, 'a stacked object floats or sinks'
                base = transform_points(np.linalg.inv(support.T_world_obj),
                                        obj.T_world_obj[None, :3, 3])[0]  # under the mass centre
                assert np.all(np.abs(base[:2]) < np.array(support.size_m[:2]) / 2)
            elif obj.placement == 'leaning':
                leaning += 1
                assert abs(lowest) < 1e-6, 'a leaning box does not touch the table'
                support = scene.get(obj.support_id)
                assert _distance_to_box_m(obj, _top_edge_points(support)).min() < 1.5e-3
            elif obj.placement in ('table', 'row', 'lying'):
                assert abs(lowest) < 1e-6, f'{obj.kind} {obj.object_id} floats'
    if kind in ('mixed', 'dense'):
        assert stacked > 0 and leaning > 0


def _top_edge_points(box: SceneObject, n: int = 200) -> np.ndarray:
    dx, dy, dz = box.size_m
    s = np.linspace(-0.5, 0.5, n)[:, None]
    edges = [np.hstack([s * dx, np.full_like(s, y * dy), np.full_like(s, dz)])
             for y in (-0.5, 0.5)]
    edges += [np.hstack([np.full_like(s, x * dx), s * dy, np.full_like(s, dz)])
              for x in (-0.5, 0.5)]
    return transform_points(box.T_world_obj, np.vstack(edges))


def _distance_to_box_m(box: SceneObject, points: np.ndarray) -> np.ndarray:
    local = transform_points(np.linalg.inv(box.T_world_obj), points)
    half = np.array(box.size_m) / 2
    outside = np.maximum(np.abs(local - [0, 0, half[2]]) - half, 0.0)
    return np.linalg.norm(outside, axis=1)


def test_obb_overlap_matches_an_exact_linear_program() -> None:
    from scipy.optimize import linprog
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(0)

    def intersect(c1: np.ndarray, A1: np.ndarray, h1: np.ndarray,
                  c2: np.ndarray, A2: np.ndarray, h2: np.ndarray) -> bool:
        rows = np.vstack([A1.T, -A1.T, A2.T, -A2.T])
        bounds = np.concatenate([h1 + A1.T @ c1, h1 - A1.T @ c1, h2 + A2.T @ c2, h2 - A2.T @ c2])
        return linprog(np.zeros(3), A_ub=rows, b_ub=bounds, bounds=[(None, None)] * 3,
                       method='highs').status == 0

    agree = 0
    for _ in range(150):
        c1, c2 = rng.normal(size=(2, 3)) * 0.3
        A1, A2 = Rotation.random(2, random_state=int(rng.integers(1 << 30))).as_matrix()
        h1, h2 = rng.uniform(0.02, 0.3, (2, 3))
        fast = obb_overlaps(c1, A1, h1, c2[None], A2[None], h2[None])[0]
        agree += fast == intersect(c1, A1, h1, c2, A2, h2)
    assert agree == 150


def test_removing_an_object_keeps_every_other_label(mixed_pair: MixedPair) -> None:
    scene, T, clean, _ = mixed_pair
    ids, counts = np.unique(clean.objects[clean.objects > 0], return_counts=True)
    victim = int(ids[np.argmax(counts)])  # the most visible object
    smaller = scene.without(victim)
    assert [o.object_id for o in smaller.objects] == [
        o.object_id for o in scene.objects if o.object_id != victim]
    before = {s.label: s.object_id for s in scene.segments()}
    assert all(before[s.label] == s.object_id for s in smaller.segments())
    config = replace(SMALL, sensor_noise=False)
    rng = np.random.default_rng(0)
    before_removal = render_frame(scene, T, intrinsics(SMALL), rng, config)
    frame = render_frame(smaller, T, intrinsics(SMALL), rng, config)
    assert np.any(before_removal.objects == victim) and not np.any(frame.objects == victim)
    with pytest.raises(KeyError):
        smaller.without(victim)


def test_write_synthetic_round_trips(tmp_path: Path) -> None:
    paths = write_synthetic(2, 7, tmp_path / 'out', SMALL, progress=False)
    assert [p.name for p in paths] == ['synth_0007_00000.npz', 'synth_0007_00001.npz']
    for index, path in enumerate(paths):
        loaded, fresh = load_frame(path), generate_frame(7, index, SMALL)
        for key in ('rgb', 'depth_m', 'K', 'labels', 'objects', 'normals'):
            np.testing.assert_array_equal(getattr(loaded, key), getattr(fresh, key))
    with pytest.raises(ConfigError):
        write_synthetic(-1, 7, tmp_path, SMALL, progress=False)
