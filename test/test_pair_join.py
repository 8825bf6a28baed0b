"""The learned merge decision: the exported trees, the pair features, the guarded join."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from moransac_core.errors import ConfigError
from moransac_core.geometry.planes import fit_plane_svd
from moransac_core.inference.pair_join import (
    DEFAULT_MODEL,
    FEATURES,
    PairFeatures,
    PairJoinConfig,
    PairModel,
    join_groups,
    load_pair_model,
    pair_candidates,
)


def _grid_patch(x0: float, x1: float, y0: float, y1: float, z: float, step: float,
                rng: np.random.Generator, noise_m: float = 0.001) -> np.ndarray:
    """Points on the plane z = ``z`` (camera looking down +z) over a rectangle."""
    x, y = np.meshgrid(np.arange(x0, x1, step), np.arange(y0, y1, step))
    points = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, z)])
    points[:, 2] += rng.normal(0, noise_m, len(points))
    return points


def _index(*point_sets: np.ndarray) -> PairFeatures:
    """PairFeatures of point sets as input clusters 0..K-1 (one grey colour, normals -z)."""
    xyz = np.concatenate(point_sets)
    labels = np.concatenate([np.full(len(p), k) for k, p in enumerate(point_sets)])
    planes = np.array([fit_plane_svd(p) for p in point_sets])
    rgb = np.full((len(xyz), 3), 0.5)
    normals = np.tile([0.0, 0.0, -1.0], (len(xyz), 1))
    # 640 x 480 pixels and this many samples: a sample spacing of 5 mm at 0.8 m.
    pixels = (0.005 / 0.8 * 615.0) ** 2 * len(xyz)
    return PairFeatures(xyz, rgb, normals, labels, planes, 615.0, pixels, PairJoinConfig())


def _feature(row: np.ndarray, name: str) -> float:
    return float(row[FEATURES.index(name)])


def test_exported_trees_give_scikit_learns_probabilities_with_missing_values() -> None:
    from sklearn.ensemble import HistGradientBoostingClassifier

    rng = np.random.default_rng(0)
    x = rng.normal(size=(600, len(FEATURES)))
    y = (x[:, 0] + 0.5 * x[:, 3] > 0).astype(int)
    x[rng.random(x.shape) < 0.1] = np.nan  # NaN takes each split's learned side
    classifier = HistGradientBoostingClassifier(max_iter=20, random_state=0).fit(x, y)
    model = PairModel.from_sklearn(classifier, 'test')
    probe = rng.normal(size=(200, len(FEATURES)))
    probe[rng.random(probe.shape) < 0.2] = np.nan
    assert np.allclose(model.probability(probe), classifier.predict_proba(probe)[:, 1],
                       rtol=0, atol=1e-12)


def test_a_saved_model_loads_the_same_and_a_wrong_file_is_refused(tmp_path: Path) -> None:
    from sklearn.ensemble import HistGradientBoostingClassifier

    rng = np.random.default_rng(1)
    x = rng.normal(size=(300, len(FEATURES)))
    model = PairModel.from_sklearn(HistGradientBoostingClassifier(max_iter=5).fit(
        x, (x[:, 1] > 0).astype(int)), 'recipe text')
    path = tmp_path / 'model.npz'
    model.save(path)
    loaded = PairModel.load(path)
    assert loaded.recipe == 'recipe text'
    assert np.array_equal(loaded.probability(x), model.probability(x))
    np.savez(tmp_path / 'other.npz', something=np.zeros(3))
    with pytest.raises(ConfigError, match='cannot read the pair classifier'):
        PairModel.load(tmp_path / 'other.npz')
    # A child index outside its tree would send the compiled walk into foreign memory.
    broken = model.left.copy()
    broken[~model.leaf] = 10 ** 6
    dataclasses.replace(model, left=broken).save(tmp_path / 'broken.npz')
    with pytest.raises(ConfigError, match='a child index lies outside its tree'):
        PairModel.load(tmp_path / 'broken.npz')
    with pytest.raises(ConfigError, match='no pair classifier at'):
        load_pair_model(tmp_path / 'missing.npz')


def test_the_shipped_model_loads_and_takes_this_versions_features() -> None:
    model = load_pair_model(DEFAULT_MODEL)
    assert model.features == FEATURES
    assert 'train_pair_join.py' in model.recipe
    probability = model.probability(np.full((3, len(FEATURES)), np.nan))
    assert ((probability >= 0) & (probability <= 1)).all()


def test_features_of_one_face_in_two_pieces_and_of_a_step() -> None:
    rng = np.random.default_rng(2)
    step, noise = 0.005, 0.0005
    left = _grid_patch(-0.10, 0.0, -0.05, 0.05, 0.8, step, rng, noise)
    right = _grid_patch(0.0, 0.10, -0.05, 0.05, 0.8, step, rng, noise)
    raised = _grid_patch(0.10, 0.20, -0.05, 0.05, 0.792, step, rng, noise)  # 8 mm up
    index = _index(left, right, raised)
    # sigma: the camera's at each piece's depth (1.66 mm at 0.8 m), above the 0.5 mm the
    # points scatter.
    assert np.allclose(index.sigma, 0.0026 * np.array([0.8, 0.8, 0.792]) ** 2, rtol=0.01)
    one_face = index.features(np.array([0]), np.array([1]))
    stepped = index.features(np.array([1]), np.array([2]))
    assert _feature(one_face, 'plane_angle_deg') < 2.0
    # Across the border each point lies 8 mm = 4.8 sigma off the other piece's plane (one
    # face: the noise, 0.3 sigma).
    assert _feature(stepped, 'border_step_sigmas') > 3.5
    assert _feature(one_face, 'border_step_sigmas') < 1.5
    # The least-squares plane of a step of h over two equal halves leaves an RMS of h / 4
    # (2 mm = 1.2 sigma) where one face leaves the noise.
    assert _feature(stepped, 'union_rms_sigmas') > 1.0
    assert _feature(one_face, 'union_rms_sigmas') < 0.6
    # The border: a 10 cm seam at 5 mm spacing holds about 20 points a side, none far off.
    assert _feature(one_face, 'log_border') > np.log10(20)
    assert _feature(one_face, 'border_gap_spacings') <= PairJoinConfig().adjacency_spacings
    # Far apart: no border at all.
    apart = index.features(np.array([0]), np.array([2]))
    assert _feature(apart, 'log_border') == 0.0
    assert np.isnan(_feature(apart, 'border_step_sigmas'))
    # Symmetric: the smaller group always comes first.
    assert np.array_equal(index.features(np.array([1]), np.array([0])), one_face,
                          equal_nan=True)


def test_touching_pairs_follow_the_groups() -> None:
    rng = np.random.default_rng(3)
    pieces = [_grid_patch(0.1 * k, 0.1 * k + 0.1, 0.0, 0.1, 0.8, 0.005, rng) for k in range(4)]
    index = _index(*pieces)
    assert index.touching(np.arange(4)).tolist() == [[0, 1], [1, 2], [2, 3]]
    assert index.touching(np.array([0, 0, 1, 1])).tolist() == [[0, 1]]
    candidates = pair_candidates(index, np.array([0, 0, 1, 1]), 2)
    assert candidates.pairs.tolist() == [[0, 1]]
    assert candidates.counts.tolist() == [len(pieces[0]) + len(pieces[1]),
                                          len(pieces[2]) + len(pieces[3])]


def test_the_join_stops_where_the_union_leaves_the_plane() -> None:
    rng = np.random.default_rng(4)
    step = 0.005
    a = _grid_patch(-0.10, 0.0, -0.05, 0.05, 0.8, step, rng)
    b = _grid_patch(0.0, 0.10, -0.05, 0.05, 0.8, step, rng)
    # A wall down from b's far edge (a box side below its top): x = 0.1, z from 0.8 to 0.9.
    y, z = np.meshgrid(np.arange(-0.05, 0.05, step), np.arange(0.8, 0.9, step))
    wall = np.column_stack([np.full(y.size, 0.1), y.ravel(), z.ravel()])
    wall[:, 0] += rng.normal(0, 0.001, len(wall))
    index = _index(a, b, wall)
    candidates = pair_candidates(index, np.arange(3), 3)
    assert candidates.pairs.tolist() == [[0, 1], [1, 2]]
    certain = np.ones(len(candidates.pairs))
    new, joins = join_groups(candidates, certain, PairJoinConfig())
    assert joins == 1 and new.tolist() == [0, 0, 1]
    # Nothing is joined below the threshold; a guard of 50 sigma lets the wall in (its points
    # lie about 2 cm, 12 sigma, from the plane of the union).
    assert join_groups(candidates, certain * 0.4, PairJoinConfig())[1] == 0
    assert join_groups(candidates, certain, PairJoinConfig(max_union_sigmas=50.0))[1] == 2


@pytest.mark.parametrize('field, value', [('join_probability', 1.0), ('part_probability', -0.1),
                                          ('max_union_sigmas', 0.0), ('enabled', 'yes'),
                                          ('model_path', 3)])
def test_bad_join_settings_are_refused(field: str, value: object) -> None:
    with pytest.raises(ConfigError, match=field):
        PairJoinConfig(**{field: value})  # type: ignore[arg-type]


def test_the_join_runs_with_the_network_only_by_default() -> None:
    assert PairJoinConfig().active(uses_network=True)
    assert not PairJoinConfig().active(uses_network=False)
    assert PairJoinConfig(enabled=True).active(uses_network=False)
    assert not PairJoinConfig(enabled=False).active(uses_network=True)


def _frame_cloud():
    from moransac_core.inference.frame import PipelineConfig, prepare_cloud
    from moransac_core.synthetic import generate_frame

    frame = generate_frame(7, 1)
    return prepare_cloud(frame, PipelineConfig(num_points=8192)).cloud


def test_the_join_only_coarsens_the_merge_and_parting_needs_its_threshold() -> None:
    from moransac_core.inference.config import MORansacConfig
    from moransac_core.inference.mo_ransac import MORansacSegmenter

    cloud = _frame_cloud()
    off = MORansacSegmenter(MORansacConfig(pair_join=PairJoinConfig(enabled=False)))
    join_only = MORansacSegmenter(MORansacConfig(pair_join=PairJoinConfig(part_probability=0)))
    plain = off.merge_groups(cloud)
    merged = join_only.merge_groups(cloud)
    # With nothing to part, the merge is the rules' own; the join then only unites groups.
    assert np.array_equal(plain.groups, merged.groups)
    assert merged.features is not None and plain.features is None
    candidates = pair_candidates(merged.features, merged.cluster_group, merged.count)
    model = load_pair_model(DEFAULT_MODEL)
    new, joins = join_groups(candidates, model.probability(candidates.features),
                             join_only.config.pair_join)
    assert int(new.max()) + 1 == merged.count - joins
    assert set(join_only.last_stage_seconds) >= {'merge', 'join', 'finish'}


def test_fps_postprocess_stays_without_the_learned_parts() -> None:
    from moransac_core.inference.config import MORansacConfig
    from moransac_core.inference.mo_ransac import MORansacSegmenter

    cloud = _frame_cloud()
    default = MORansacSegmenter(MORansacConfig(variant='fps-postprocess')).segment(cloud)
    off = MORansacSegmenter(MORansacConfig(variant='fps-postprocess',
                                           pair_join=PairJoinConfig(enabled=False)))
    assert np.array_equal(default.labels, off.segment(cloud).labels)


def test_a_missing_pair_classifier_is_one_clear_error(tmp_path: Path) -> None:
    from moransac_core.errors import MethodUnavailableError
    from moransac_core.inference.config import MORansacConfig
    from moransac_core.inference.mo_ransac import MORansacSegmenter

    config = MORansacConfig(variant='fps-postprocess', pair_join=PairJoinConfig(
        enabled=True, model_path=tmp_path / 'none.npz'))
    with pytest.raises(MethodUnavailableError, match='fps-postprocess: no pair classifier at'):
        MORansacSegmenter(config)


def test_the_compiled_forest_gives_the_numpy_walks_scores(monkeypatch) -> None:
    from moransac_core.jit import NO_JIT_ENV

    model = load_pair_model(DEFAULT_MODEL)
    rng = np.random.default_rng(5)
    x = rng.normal(size=(64, len(FEATURES))) * 3
    x[rng.random(x.shape) < 0.1] = np.nan
    compiled = model.probability(x)
    monkeypatch.setenv(NO_JIT_ENV, '1')
    reference = model.probability(x)
    # Each sums the same leaves in the same order: the same numbers.
    assert np.array_equal(compiled, reference)
