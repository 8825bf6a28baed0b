"""
The plane-level metrics (EVOPS's definitions): small label pairs worked out by hand, and the
EVOPS package's own numbers on 60 random pairs (test/evops_reference.json, written by
scripts/evops_reference.py with evops 1.0.0 in a throwaway environment).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from moransac_core.evaluation.planes import PLANE_METRICS, plane_scores

REFERENCE = Path(__file__).resolve().parent / 'evops_reference.json'


def _scores(pred: list[int], gt: list[int]) -> dict[str, float]:
    return plane_scores(np.array(pred), np.array(gt))


def test_a_perfect_labeling_under_any_names_scores_one_and_no_error() -> None:
    gt = [0, 1, 1, 1, 2, 2, 3, 3, 3, 3]
    for pred in (gt, [0, 7, 7, 7, 4, 4, 9, 9, 9, 9]):
        assert _scores(pred, gt) == {'precision': 1.0, 'recall': 1.0, 'f': 1.0, 'pq': 1.0,
                                     'under_seg': 0.0, 'over_seg': 0.0, 'missed': 0.0,
                                     'noise': 0.0}


def test_two_faces_in_one_cluster_is_under_segmentation() -> None:
    # IoU 4/8 with each face: no match, one prediction overlapping two faces in part.
    s = _scores([5] * 8, [1, 1, 1, 1, 2, 2, 2, 2])
    assert (s['precision'], s['recall'], s['f'], s['pq']) == (0.0, 0.0, 0.0, 0.0)
    assert (s['under_seg'], s['over_seg'], s['missed'], s['noise']) == (1.0, 0.0, 0.0, 0.0)


def test_one_face_in_two_clusters_is_over_segmentation() -> None:
    s = _scores([1, 1, 1, 1, 2, 2, 2, 2], [1] * 8)
    assert (s['precision'], s['recall'], s['f']) == (0.0, 0.0, 0.0)
    assert (s['under_seg'], s['over_seg'], s['missed'], s['noise']) == (0.0, 1.0, 0.0, 0.0)


def test_a_face_counts_found_from_iou_three_quarters() -> None:
    # 3 of 4 points, nothing else: IoU exactly 0.75 matches; 2 of 3 (0.67) does not.
    s = _scores([1, 1, 1, 0], [1, 1, 1, 1])
    assert (s['precision'], s['recall'], s['f'], s['pq']) == (1.0, 1.0, 1.0, 0.75)
    s = _scores([1, 1, 0], [1, 1, 1])
    assert (s['precision'], s['recall'], s['f'], s['pq']) == (0.0, 0.0, 0.0, 0.0)
    # ... and the unmatched face overlapped only by that one cluster is missed, the cluster
    # noise (it overlaps nothing else).
    assert (s['missed'], s['noise']) == (1.0, 1.0)


def test_unsegmented_points_are_no_plane_but_count_in_each_union() -> None:
    s = _scores([0] * 6, [1, 1, 1, 2, 2, 2])  # nothing segmented: every face missed
    assert (s['precision'], s['recall'], s['missed'], s['noise']) == (0.0, 0.0, 1.0, 0.0)
    # A cluster on unlabelled points is noise; the face beside it found: P 1/2, R 1, F 2/3.
    s = _scores([1, 1, 1, 1, 2, 2, 2, 2], [1, 1, 1, 1, 0, 0, 0, 0])
    assert (s['precision'], s['recall'], s['noise'], s['missed']) == (0.5, 1.0, 0.5, 0.0)
    assert s['f'] == pytest.approx(2 / 3) and s['pq'] == pytest.approx(2 / 3)
    # A face whose points are half unsegmented in the prediction: IoU 1/2, no match.
    s = _scores([1, 1, 0, 0], [1, 1, 1, 1])
    assert s['recall'] == 0.0 and s['missed'] == 1.0


def test_the_numbers_are_those_of_the_evops_package() -> None:
    reference = json.loads(REFERENCE.read_text())
    assert reference['source'].startswith('evops 1.0.0')
    cases = reference['cases']
    assert len(cases) == 60
    for case in cases:
        ours = plane_scores(np.array(case['pred']), np.array(case['gt']))
        assert set(ours) == set(PLANE_METRICS)
        for key, value in case['evops'].items():  # ratios of small counts: to rounding
            assert ours[key] == pytest.approx(value, abs=1e-12), (key, case)
    # The reference exercises the metrics, not only their zeros.
    for key in PLANE_METRICS:
        values = {round(case['evops'][key], 6) for case in cases}
        assert len(values) > 3, (key, values)


@pytest.mark.parametrize('pred, gt, message', [
    (np.zeros(3, int), np.zeros(4, int), 'one length'),
    (np.zeros((2, 2), int), np.zeros((2, 2), int), 'one length'),
    (np.zeros(3), np.zeros(3, int), 'integers'),
])
def test_bad_input_is_one_clear_error(pred, gt, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        plane_scores(pred, gt)
