"""The seal_aware strategy against the centroid rule on frames whose flaws are known."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from moransac_core.geometry.transforms import rotation_from_approach
from moransac_core.grasp import (
    CandidateFileError,
    GraspCandidates,
    GraspConfig,
    select_grasp_in_frame,
)
from moransac_core.grasp.seal import edge_clearance
from moransac_core.io.frames import Frame

TABLE_Z_M = 0.6
TOP_Z_M = 0.5
RADIUS_M = GraspConfig().cup_radius_m
NEEDED_M = RADIUS_M + GraspConfig().edge_margin_m


def _frame(tops: list[tuple[float, float, float, float, float, int]], noise_m: float = 0.0005,
           seed: int = 0) -> Frame:
    """
    A camera looking straight down at a table 0.6 m away (label 1), with box tops given as
    ``(x0, x1, y0, y1, z, label)`` in the camera frame; rays between tops reach the table.
    """
    height, width, f = 240, 320, 300.0
    K = np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1]])
    v, u = np.mgrid[0:height, 0:width]
    rx, ry = (u - K[0, 2]) / f, (v - K[1, 2]) / f
    depth = np.full((height, width), TABLE_Z_M)
    labels = np.ones((height, width), np.int32)
    for x0, x1, y0, y1, z, label in tops:
        inside = (rx * z >= x0) & (rx * z <= x1) & (ry * z >= y0) & (ry * z <= y1) & (z < depth)
        depth[inside], labels[inside] = z, label
    depth += np.random.default_rng(seed).normal(0, noise_m, depth.shape)
    rgb = np.full((height, width, 3), 128, np.uint8)
    return Frame(rgb=rgb, depth_m=depth.astype(np.float32), K=K, labels=labels)


def test_touching_boxes_merged_into_one_cluster() -> None:
    """Two coplanar tops 3 mm apart, segmented as one cluster: the centroid lies near the
    gap, the seal-aware spot lies a cup radius and the margin inside one top."""
    gap = 0.003
    frame = _frame([(-0.09, -gap / 2, -0.05, 0.05, TOP_Z_M, 2),
                    (gap / 2, 0.07, -0.05, 0.05, TOP_Z_M, 2)])
    centroid = select_grasp_in_frame(frame, frame.labels).best
    assert centroid.cluster == 2 and abs(centroid.point[0]) < RADIUS_M  # the cup spans the gap
    selection = select_grasp_in_frame(frame, frame.labels, GraspConfig(strategy='seal_aware'))
    spot = selection.best
    assert spot.cluster == 2
    x, y = spot.point[:2]
    cell_m = 0.003  # about 1.5 pixel pitches at 0.5 m
    assert abs(x) >= NEEDED_M - cell_m and abs(y) <= 0.05 - NEEDED_M + cell_m
    assert -0.09 + NEEDED_M - cell_m <= x <= 0.07 - NEEDED_M + cell_m
    assert np.allclose(spot.approach, (0, 0, 1), atol=0.02)
    assert spot.height_m == pytest.approx(TABLE_Z_M - TOP_Z_M, abs=0.002)
    assert np.all(np.diff(selection.candidates.score) <= 0)


def test_a_step_under_the_cup_is_refused() -> None:
    """Two tops 6 mm apart in height, touching, labelled as one cluster: every kept spot's
    cup lies on one side of the step."""
    frame = _frame([(-0.09, 0.0, -0.05, 0.05, TOP_Z_M, 2),
                    (0.0, 0.09, -0.05, 0.05, TOP_Z_M + 0.006, 2)])
    selection = select_grasp_in_frame(frame, frame.labels, GraspConfig(strategy='seal_aware'))
    assert len(selection.candidates) >= 2
    assert np.all(np.abs(selection.candidates.point[:, 0]) >= RADIUS_M - 0.002)
    assert selection.best.point[2] == pytest.approx(TOP_Z_M, abs=0.002)  # the higher top


def test_prefers_the_top_of_the_pile_unless_the_cup_does_not_fit() -> None:
    low = (-0.10, -0.01, -0.05, 0.05, TOP_Z_M, 2)
    config = GraspConfig(strategy='seal_aware')
    roomy = _frame([low, (0.01, 0.09, -0.04, 0.04, TOP_Z_M - 0.05, 3)])
    assert select_grasp_in_frame(roomy, roomy.labels, config).best.cluster == 3
    narrow = _frame([low, (0.01, 0.035, -0.04, 0.04, TOP_Z_M - 0.05, 3)])  # 2.5 cm wide
    selection = select_grasp_in_frame(narrow, narrow.labels, config)
    assert selection.best.cluster == 2
    assert 'smaller than the cup' in {s.label: s.reason for s in selection.skipped}[3]


def test_speckle_is_not_an_edge_but_a_seam_is() -> None:
    grid = np.stack(np.meshgrid(np.arange(100), np.arange(100), indexing='ij'), -1)
    uv = grid.reshape(-1, 2) * 0.001  # a 10 cm square at 1 mm pitch
    speckle = np.ones(len(uv), bool)
    speckle[np.random.default_rng(1).choice(len(uv), 60, replace=False)] = False
    clearance, _, cell = edge_clearance(uv[speckle])
    assert clearance.max() == pytest.approx(0.05, abs=2 * cell)
    seam = uv[np.abs(uv[:, 0] - 0.05) > 0.002]  # a 3 mm seam across the middle
    clearance, _, cell = edge_clearance(seam)
    assert clearance.max() == pytest.approx(0.025, abs=2 * cell)


def test_candidates_transform_sort_save_load(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    approach = rng.normal(size=(5, 3))
    approach /= np.linalg.norm(approach, axis=1, keepdims=True)
    candidates = GraspCandidates(rng.uniform(size=5), rng.normal(size=(5, 3)), approach,
                                 np.arange(5, dtype=np.int64))
    ordered = candidates.sort_by_score()
    assert np.all(np.diff(ordered.score) <= 0)
    assert sorted(ordered.cluster.tolist()) == list(range(5))
    T = np.eye(4)
    T[:3, :3] = rotation_from_approach(np.array([0.0, 0.6, 0.8]))
    T[:3, 3] = (0.1, -0.2, 0.3)
    moved = candidates.transform(T)
    back = moved.transform(np.linalg.inv(T))
    assert np.allclose(back.point, candidates.point) and np.allclose(back.approach, approach)
    assert np.allclose(np.linalg.norm(moved.approach, axis=1), 1.0)
    loaded = GraspCandidates.load(candidates.save(tmp_path / 'c.npz'))
    for name in ('score', 'point', 'approach', 'cluster'):
        assert np.array_equal(getattr(loaded, name), getattr(candidates, name))
    np.savez(tmp_path / 'bad.npz', score=np.zeros(2), point=np.zeros((3, 3)),
             approach=np.zeros((2, 3)), cluster=np.zeros(2))
    with pytest.raises(CandidateFileError, match='point must have shape'):
        GraspCandidates.load(tmp_path / 'bad.npz')
    (tmp_path / 'junk.npz').write_text('not a zip')
    with pytest.raises(CandidateFileError, match='not a grasp candidate file'):
        GraspCandidates.load(tmp_path / 'junk.npz')


def test_rotation_from_approach_is_right_handed_with_z_along_the_approach() -> None:
    for approach in ([0.0, 0, 1], [1.0, 0, 0], [0.0, -1, 0], [0.3, 0.4, -0.866]):
        R = rotation_from_approach(np.array(approach), None)
        assert np.allclose(R[:, 2], np.array(approach) / np.linalg.norm(approach))
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
    R = rotation_from_approach(np.array([0.0, 0, 1]), np.array([0.0, 1, 0.5]))
    assert np.allclose(R[:, 0], (0, 1, 0))
