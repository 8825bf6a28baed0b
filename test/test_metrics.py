"""VOI, RI and SC against hand-computed tables, sklearn and naive twins; voxel evaluation."""

from __future__ import annotations

import dataclasses
import math
import random
import time
from collections import Counter, defaultdict

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import entropy
from sklearn.metrics import mutual_info_score, rand_score

from moransac_core.errors import ConfigError
from moransac_core.evaluation.metrics import (
    MetricsConfig,
    contingency_table,
    evaluate_labels,
    label_scores,
    object_purity_error,
    rand_index,
    segmentation_covering,
    variation_of_information,
    voxel_majority_labels,
)
from moransac_core.evaluation.planes import plane_scores

# --------------------------------------------------------------------------- naive twins


def contingency_naive(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Dense (P, G) table by a Python loop over the points."""
    pred_values, gt_values = sorted(set(pred.tolist())), sorted(set(gt.tolist()))
    table = np.zeros((len(pred_values), len(gt_values)), np.int64)
    for p, g in zip(pred.tolist(), gt.tolist(), strict=True):
        table[pred_values.index(p), gt_values.index(g)] += 1
    return table


def voi_naive(pred: np.ndarray, gt: np.ndarray) -> float:
    """PlaneRCNN's formula H1 + H2 - 2 MI on the dense joint distribution, in bits."""
    joint = contingency_naive(pred, gt) / len(pred)
    p, q = joint.sum(1), joint.sum(0)
    h1, h2 = -sum(x * math.log2(x) for x in p), -sum(x * math.log2(x) for x in q)
    mi = sum(joint[i, j] * math.log2(joint[i, j] / (p[i] * q[j]))
             for i in range(len(p)) for j in range(len(q)) if joint[i, j] > 0)
    return h1 + h2 - 2 * mi


def rand_naive(pred: np.ndarray, gt: np.ndarray) -> float:
    """Count agreeing pairs one by one."""
    n = len(pred)
    if n < 2:
        return 1.0
    agree = sum((pred[i] == pred[j]) == (gt[i] == gt[j])
                for i in range(n) for j in range(i + 1, n))
    return agree / (n * (n - 1) / 2)


def covering_naive(pred: np.ndarray, gt: np.ndarray) -> float:
    """Mean of both coverings with IoUs from boolean masks."""
    def covering(regions: np.ndarray, by: np.ndarray) -> float:
        total = 0.0
        for r in np.unique(regions):
            mask = regions == r
            best = max((mask & (by == s)).sum() / (mask | (by == s)).sum() for s in np.unique(by))
            total += mask.sum() * best
        return total / len(regions)
    return 0.5 * (covering(gt, pred) + covering(pred, gt))


def voxel_majority_naive(xyz: np.ndarray, labels: np.ndarray, voxel_m: float) -> np.ndarray:
    """Group points into a dict keyed by cell, vote with Counter, emit in sorted cell order."""
    votes: dict[tuple[int, int, int], Counter] = defaultdict(Counter)
    for point, label in zip(xyz.astype(np.float64), labels.tolist(), strict=True):
        cell = tuple(int(c) for c in np.floor(point / voxel_m))
        votes[cell][label] += 1
    out = []
    for cell in sorted(votes):
        best = max(votes[cell].values())
        out.append(min(label for label, count in votes[cell].items() if count == best))
    return np.array(out)


def object_purity_naive(pred: np.ndarray, objects: np.ndarray) -> float:
    """Vote each cluster's objects with Counter; count the points outside its majority."""
    votes: dict[int, Counter] = defaultdict(Counter)
    for cluster, obj in zip(pred.tolist(), objects.tolist(), strict=True):
        if cluster > 0 and obj >= 0:
            votes[cluster][obj] += 1
    total = sum(sum(counts.values()) for counts in votes.values())
    wrong = sum(sum(counts.values()) - max(counts.values()) for counts in votes.values())
    return wrong / total if total else 0.0


labelings = st.integers(1, 60).flatmap(lambda n: st.tuples(
    st.lists(st.integers(-2, 6), min_size=n, max_size=n),
    st.lists(st.integers(0, 4), min_size=n, max_size=n),
))

# --------------------------------------------------------------------------- object purity

# Ten points; cluster 0 and -1 are no clusters, object -1 is unknown:
#     pred    = [1, 1, 1,  1, 2, 2, 0, 0, 3, -1]
#     objects = [5, 5, 0, -1, 7, 7, 5, 0, 0,  4]
# cluster 1: known objects 5, 5, 0 -> majority 5, 1 point elsewhere (the table point)
# cluster 2: 7, 7 -> 0 elsewhere;   cluster 3: 0 (the table alone) -> 0 elsewhere
# clustered points with a known object: 3 + 2 + 1 = 6  ->  error = 1 / 6.
def test_object_purity_hand_computed() -> None:
    pred = np.array([1, 1, 1, 1, 2, 2, 0, 0, 3, -1])
    objects = np.array([5, 5, 0, -1, 7, 7, 5, 0, 0, 4])
    assert object_purity_error(pred, objects) == pytest.approx(1 / 6, abs=1e-12)
    # The table (object 0) is an object: a cluster over the table and one box top is impure.
    assert object_purity_error(np.array([1, 1, 1, 1]), np.array([0, 0, 0, 2])) == 0.25
    # Clusters split inside one object are pure; nothing clustered is vacuously pure.
    assert object_purity_error(np.array([1, 2, 3, 3]), np.array([4, 4, 4, 4])) == 0.0
    assert object_purity_error(np.array([0, 0, -1]), np.array([1, 2, 3])) == 0.0
    assert object_purity_error(np.array([1, 1]), np.array([-1, -1])) == 0.0
    with pytest.raises(ValueError, match='same length'):
        object_purity_error(np.array([1, 1]), np.array([1]))
    with pytest.raises(ValueError, match='integer labels'):
        object_purity_error(np.array([1.0]), np.array([1]))


@settings(max_examples=200, deadline=None)
@given(labelings)
def test_object_purity_equals_naive_twin(pair: tuple[list[int], list[int]]) -> None:
    pred, gt = np.array(pair[0]), np.array(pair[1]) - 1  # object ids -1 (unknown) .. 3
    value = object_purity_error(pred, gt)
    assert value == pytest.approx(object_purity_naive(pred, gt), abs=1e-12)
    assert 0.0 <= value < 1.0


# --------------------------------------------------------------------------- hand-computed table

# Six points:          pred = [0, 0, 1, 1, 1, 1],  gt = [0, 0, 0, 1, 1, 1]
#
#                gt 0   gt 1  | a_i
#     pred 0       2      0   |  2
#     pred 1       1      3   |  4
#     ---------------------------
#     b_j          3      3   |  N = 6
#
# RI:  sum a^2 = 20, sum b^2 = 18, sum n^2 = 14  ->  disagreeing pairs = (20 + 18) / 2 - 14 = 5
#      of 15 pairs  ->  RI = 1 - 5 / 15 = 2 / 3.
# VOI: H(P) = log2 3 - 2/3, H(G) = 1, H(P, G) = 1/3 log2 3 + 1/6 log2 6 + 1/2 = 1/2 log2 3 + 2/3
#      VOI = 2 H(P, G) - H(P) - H(G) = 1 bit exactly.
# SC:  IoU(p0, g0) = 2 / 3,  IoU(p1, g0) = 1 / 6,  IoU(p1, g1) = 3 / 4  (p0, g1 disjoint)
#      covering of G by P = (3 * 2/3 + 3 * 3/4) / 6 = 17 / 24
#      covering of P by G = (2 * 2/3 + 4 * 3/4) / 6 = 13 / 18
#      SC = (17/24 + 13/18) / 2 = 103 / 144.
HAND_PRED = np.array([0, 0, 1, 1, 1, 1])
HAND_GT = np.array([0, 0, 0, 1, 1, 1])


def test_hand_computed_table() -> None:
    table = contingency_table(HAND_PRED, HAND_GT)
    np.testing.assert_array_equal(table.toarray(), [[2, 0], [1, 3]])
    assert table.dtype == np.int64
    assert variation_of_information(HAND_PRED, HAND_GT) == pytest.approx(1.0, abs=1e-12)
    assert rand_index(HAND_PRED, HAND_GT) == pytest.approx(2 / 3, abs=1e-12)
    assert segmentation_covering(HAND_PRED, HAND_GT) == pytest.approx(103 / 144, abs=1e-12)
    assert label_scores(HAND_PRED, HAND_GT) == pytest.approx(
        {'voi': 1.0, 'ri': 2 / 3, 'sc': 103 / 144}, abs=1e-12)


# Label 0 is an ordinary segment: relabelling it to 7 changes nothing, while merging it into
# segment 1 does (here pred [0, 0, 1, 1] vs gt [1, 1, 1, 1]: one gt segment of 4 points).
#
#                gt 1  | a_i       RI  = 1 - ((4 + 4 + 16) / 2 - 8) / 6 = 1 - 4 / 6 = 1 / 3
#     pred 0       2   |  2        VOI = H(P) + H(G) - 2 I = 1 + 0 - 0 = 1 bit
#     pred 1       2   |  2        IoU(p0, g1) = IoU(p1, g1) = 2 / 4, so both coverings are 1 / 2
#     b_j          4   |  N = 4    SC  = (1/2 + 1/2) / 2 = 1 / 2
def test_label_zero_is_an_ordinary_segment() -> None:
    pred, gt = np.array([0, 0, 1, 1]), np.array([1, 1, 1, 1])
    assert variation_of_information(pred, gt) == pytest.approx(1.0)
    assert rand_index(pred, gt) == pytest.approx(1 / 3)
    assert segmentation_covering(pred, gt) == pytest.approx(0.5)
    assert label_scores(np.array([7, 7, 1, 1]), gt) == label_scores(pred, gt)
    assert label_scores(np.array([1, 1, 1, 1]), gt) == {'voi': 0.0, 'ri': 1.0, 'sc': 1.0}


# --------------------------------------------------------------------------- properties


@settings(max_examples=150, deadline=None)
@given(labelings)
def test_rand_index_equals_sklearn(pair: tuple[list[int], list[int]]) -> None:
    pred, gt = np.array(pair[0]), np.array(pair[1])
    assert rand_index(pred, gt) == pytest.approx(rand_score(gt, pred), abs=1e-12)
    assert rand_index(pred, gt) == pytest.approx(rand_naive(pred, gt), abs=1e-12)


@settings(max_examples=150, deadline=None)
@given(labelings)
def test_voi_and_sc_equal_naive_twins_and_sklearn_entropies(
    pair: tuple[list[int], list[int]],
) -> None:
    pred, gt = np.array(pair[0]), np.array(pair[1])
    voi = variation_of_information(pred, gt)
    assert voi == pytest.approx(voi_naive(pred, gt), abs=1e-9)
    from_libraries = (entropy(np.unique(pred, return_counts=True)[1], base=2)
                      + entropy(np.unique(gt, return_counts=True)[1], base=2)
                      - 2 * mutual_info_score(gt, pred) / math.log(2))
    assert voi == pytest.approx(from_libraries, abs=1e-9)
    assert segmentation_covering(pred, gt) == pytest.approx(covering_naive(pred, gt), abs=1e-12)
    np.testing.assert_array_equal(contingency_table(pred, gt).toarray(),
                                  contingency_naive(pred, gt))


@settings(max_examples=100, deadline=None)
@given(labelings, st.randoms(use_true_random=False))
def test_identity_symmetry_and_permutation_invariance(
    pair: tuple[list[int], list[int]], rnd: random.Random,
) -> None:
    pred, gt = np.array(pair[0]), np.array(pair[1])
    assert label_scores(gt, gt) == {'voi': 0.0, 'ri': 1.0, 'sc': 1.0}
    forward, backward = label_scores(pred, gt), label_scores(gt, pred)
    assert forward == pytest.approx(backward, abs=1e-12)
    # Any bijection of label values, to large and negative ones too, leaves every score alone.
    values = sorted(set(pred.tolist()))
    targets = rnd.sample(range(-1000, 1000), len(values))
    renamed = np.array([targets[values.index(v)] for v in pred.tolist()])
    assert label_scores(renamed, gt) == pytest.approx(forward, abs=1e-12)
    assert 0.0 <= forward['ri'] <= 1.0 and 0.0 <= forward['sc'] <= 1.0 and forward['voi'] >= 0


def test_single_point_and_single_segment() -> None:
    assert label_scores(np.array([3]), np.array([5])) == {'voi': 0.0, 'ri': 1.0, 'sc': 1.0}
    # One gt segment against N singletons: VOI = log2 N, RI = 0, and every IoU is 1 / N so
    # both coverings, and SC, are 1 / N.
    scores = label_scores(np.arange(8), np.zeros(8, int))
    assert scores == pytest.approx({'voi': 3.0, 'ri': 0.0, 'sc': 1 / 8})


def test_bad_label_arrays_raise_value_error() -> None:
    with pytest.raises(ValueError, match='same length'):
        rand_index(np.zeros(3, int), np.zeros(4, int))
    with pytest.raises(ValueError, match='integer labels'):
        variation_of_information(np.zeros(3), np.zeros(3, int))
    with pytest.raises(ValueError, match='1-D'):
        segmentation_covering(np.zeros((2, 2), int), np.zeros((2, 2), int))
    with pytest.raises(ValueError, match='empty'):
        label_scores(np.zeros(0, int), np.zeros(0, int))


def test_300k_points_are_fast() -> None:
    rng = np.random.default_rng(11)
    pred, gt = rng.integers(0, 40, 300_000), rng.integers(0, 25, 300_000)
    start = time.perf_counter()
    scores = label_scores(pred, gt)
    assert time.perf_counter() - start < 3.0
    assert scores['ri'] == pytest.approx(rand_score(gt, pred), abs=1e-12)


# --------------------------------------------------------------------------- voxels


def test_voxel_majority_hand_example() -> None:
    # 0.1 m voxels. Cell (-1, 0, 0): one point; cell (0, 0, 0): three; cell (1, 0, 0): two.
    xyz = np.array([
        [0.01, 0.01, 0.01], [0.02, 0.03, 0.04], [0.05, 0.05, 0.05],  # cell (0, 0, 0)
        [0.15, 0.05, 0.05], [0.19, 0.02, 0.08],  # cell (1, 0, 0)
        [-0.05, 0.01, 0.01],  # cell (-1, 0, 0)
    ])
    pred = np.array([3, 3, 7, 5, 4, 9])  # majority 3; tie 5 / 4 -> smaller label 4; 9
    gt = np.array([1, 2, 2, 0, 0, 1])  # majority 2; 0; 1
    # Voxels come in sorted cell order: (-1, 0, 0), (0, 0, 0), (1, 0, 0).
    np.testing.assert_array_equal(voxel_majority_labels(xyz, pred, 0.1), [9, 3, 4])
    both = voxel_majority_labels(xyz, [pred, gt], 0.1)
    np.testing.assert_array_equal(both, [[9, 3, 4], [1, 2, 0]])
    np.testing.assert_array_equal(voxel_majority_labels(xyz, np.stack([pred, gt]), 0.1), both)
    np.testing.assert_array_equal(voxel_majority_labels(xyz, pred, 0.0), pred)  # no voxels


def test_voxel_majority_equals_naive_twin() -> None:
    rng = np.random.default_rng(5)
    xyz = rng.uniform(-0.3, 0.3, (3000, 3)) + np.array([0.0, 0.0, 1.0])
    labels = rng.integers(-1, 4, 3000)
    for voxel_m in (0.01, 0.05, 0.2):
        np.testing.assert_array_equal(voxel_majority_labels(xyz, labels, voxel_m),
                                      voxel_majority_naive(xyz, labels, voxel_m))


def test_voxel_majority_rejects_bad_input() -> None:
    xyz = np.zeros((3, 3))
    with pytest.raises(ValueError, match=r'\(N, 3\)'):
        voxel_majority_labels(np.zeros((3, 2)), np.zeros(3, int))
    with pytest.raises(ValueError, match='entries for 3 points'):
        voxel_majority_labels(xyz, np.zeros(4, int))
    with pytest.raises(ValueError, match='NaN'):
        voxel_majority_labels(np.full((3, 3), np.nan), np.zeros(3, int))
    with pytest.raises(ConfigError):
        voxel_majority_labels(xyz, np.zeros(3, int), -0.01)


# --------------------------------------------------------------------------- evaluate_labels


#: What a perfect labeling scores: no information lost, every face found whole.
PERFECT = {'voi': 0.0, 'ri': 1.0, 'sc': 1.0, 'precision': 1.0, 'recall': 1.0, 'f': 1.0,
           'pq': 1.0, 'under_seg': 0.0, 'over_seg': 0.0, 'missed': 0.0, 'noise': 0.0}


def _plane_image() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 4x4 image of a plane at z = 1 m, 1 cm per pixel, pixel centres at 0.5 cm + k cm."""
    K = np.array([[100.0, 0, -0.5], [0, 100.0, -0.5], [0, 0, 1]])
    depth = np.ones((4, 4), np.float32)
    gt = np.array([[1, 1, 2, 2],
                   [1, 1, 2, 2],
                   [0, 0, 3, 3],
                   [0, 0, 3, 3]])
    return depth, K, gt


def test_evaluate_labels_on_hand_made_voxels() -> None:
    depth, K, gt = _plane_image()
    # 2 cm voxels hold the 2x2 blocks. Majorities: block (0, 0) pred 5 (3 of 4), block (0, 1)
    # pred 6 (tie 6 / 8 -> 6), block (1, 0) pred 5, block (1, 1) pred 5.
    pred = np.array([[5, 5, 6, 8],
                     [5, 9, 6, 8],
                     [5, 5, 5, 5],
                     [5, 5, 5, 5]])
    voxel_pred, voxel_gt = np.array([5, 6, 5, 5]), np.array([1, 2, 0, 3])
    assert evaluate_labels(pred, gt, depth, K, voxel_m=0.02) == pytest.approx(
        {**label_scores(voxel_pred, voxel_gt), **plane_scores(voxel_pred, voxel_gt)})
    # Without voxels every pixel counts.
    assert evaluate_labels(pred, gt, depth, K, voxel_m=0.0) == pytest.approx(
        {**label_scores(pred.ravel(), gt.ravel()), **plane_scores(pred.ravel(), gt.ravel())})
    assert evaluate_labels(gt, gt, depth, K) == PERFECT
    # A prediction's -1 (points left unassigned) is unsegmented for the plane-level metrics:
    # face 1 and 3 found, face 2 left unassigned and missed.
    unassigned = np.where(gt == 2, -1, gt)
    scores = evaluate_labels(unassigned, gt, depth, K, voxel_m=0.0)
    assert (scores['precision'], scores['recall'], scores['missed']) == (1.0, 2 / 3, 1 / 3)


def test_evaluate_labels_object_purity_on_hand_made_voxels() -> None:
    depth, K, gt = _plane_image()
    pred = np.array([[5, 5, 6, 8],
                     [5, 9, 6, 8],
                     [5, 5, 5, 5],
                     [5, 5, 5, 5]])
    objects = np.array([[0, 0, 1, 1],
                        [0, 0, 1, 1],
                        [0, 0, 2, 2],
                        [0, 0, 2, 2]])
    # 2 cm voxels (the 2x2 blocks): pred 5, 6, 5, 5 with objects 0, 1, 0, 2. Cluster 5 holds
    # objects 0, 0, 2 -> 1 of the 4 voxels is off its cluster's majority object.
    scores = evaluate_labels(pred, gt, depth, K, 0.02, objects)
    assert scores['object_purity_err'] == pytest.approx(1 / 4)
    assert {k: v for k, v in scores.items() if k != 'object_purity_err'} == pytest.approx(
        evaluate_labels(pred, gt, depth, K, 0.02))
    # Pixels: cluster 5 has 11 pixels, 7 on object 0 and 4 on object 2; 6, 8, 9 are pure.
    assert evaluate_labels(pred, gt, depth, K, 0.0, objects)['object_purity_err'] == (
        pytest.approx(4 / 16))
    # Invalid depth and ignored ground truth are left out here too.
    depth[2:, 2:] = 0.0
    assert evaluate_labels(pred, gt, depth, K, 0.0, objects)['object_purity_err'] == 0.0
    assert evaluate_labels(gt, gt, depth, K, 0.02, objects)['object_purity_err'] == 0.0
    with pytest.raises(ValueError, match='objects_image shape'):
        evaluate_labels(pred, gt, depth, K, 0.02, objects[:3])


def test_invalid_depth_and_ignored_gt_are_excluded() -> None:
    rng = np.random.default_rng(2)
    K = np.array([[300.0, 0, 20], [0, 300.0, 15], [0, 0, 1]])
    depth = rng.uniform(0.5, 1.0, (30, 40)).astype(np.float32)
    gt = rng.integers(0, 4, (30, 40))
    pred = gt.copy()
    depth[:5], depth[5, :10] = 0.0, np.nan  # invalid depth
    gt[20:, 30:] = -1  # not annotated
    pred[:6] = rng.integers(10, 20, (6, 40))  # garbage where depth is invalid ...
    pred[20:, 30:] = 99  # ... and where the ground truth is ignored
    pred[5, 10:] = gt[5, 10:]  # row 5 is valid from column 10 on
    for voxel_m in (0.0, 0.005):
        assert evaluate_labels(pred, gt, depth, K, voxel_m) == PERFECT
    # A wrong label on a valid, annotated pixel is seen.
    pred[10, 10] = 50
    assert evaluate_labels(pred, gt, depth, K, 0.0)['ri'] < 1.0


def test_evaluate_labels_rejects_bad_input() -> None:
    depth, K, gt = _plane_image()
    with pytest.raises(ValueError, match='does not match depth'):
        evaluate_labels(gt[:3], gt, depth, K)
    with pytest.raises(ValueError, match=r'K must be \(3, 3\)'):
        evaluate_labels(gt, gt, depth, K[:2])
    with pytest.raises(ValueError, match='no pixel'):
        evaluate_labels(gt, gt, np.zeros_like(depth), K)
    with pytest.raises(ValueError, match='no pixel'):
        evaluate_labels(gt, np.full_like(gt, -1), depth, K)


def test_metrics_config() -> None:
    assert MetricsConfig().voxel_m == 0.005
    assert MetricsConfig(voxel_m=0.01).voxel_m == 0.01
    assert MetricsConfig(voxel_m=0).voxel_m == 0
    with pytest.raises(dataclasses.FrozenInstanceError):
        MetricsConfig().voxel_m = 0.02  # type: ignore[misc]
    for bad in (-0.005, float('nan'), float('inf'), '0.005', True, None):
        with pytest.raises(ConfigError, match='voxel_m'):
            MetricsConfig(voxel_m=bad)  # type: ignore[arg-type]
