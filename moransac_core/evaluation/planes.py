"""
Plane-level metrics as the EVOPS benchmark defines them: precision, recall, F, PQ and more.

Precision, recall and F at IoU 0.75, PQ, under- and over-segmentation, missed and noise
planes. EVOPS (Kornilova et al., "EVOPS Benchmark: Evaluation of Plane Segmentation from RGBD and
LiDAR Data", IROS 2022) ships its definitions as the ``evops`` package; this module computes
the same numbers as ``evops.metrics`` 1.0.0 (``precision``, ``recall``, ``fScore``,
``panoptic`` with ``iou``, ``usr``, ``osr``, ``missed``, ``noise``; ``tp_condition='iou'``),
from a contingency table in numpy, with no dependency on it. Label 0 is unsegmented on both
sides (never a plane, but its points count in every plane's union); every other label is a
plane. With ``IoU(p, g) = |p & g| / |p | g|`` over points:

* a predicted plane and a ground-truth plane **match** at ``IoU >= 0.75`` (``iou_threshold``),
  each ground-truth plane (in label order) taking the first unused prediction (in label
  order) that passes; TP is the number of matches. Precision is TP over the predicted
  planes, recall TP over the ground-truth planes, F their harmonic mean.
* **PQ** (EVOPS's panoptic with the IoU metric) is F times the mean IoU of each predicted
  plane's first ground-truth plane at or over the threshold.
* A pair **overlaps in part** at ``IoU >= 0.2`` (``part_threshold``). Under-segmentation: the
  share of predicted planes overlapping two or more ground-truth planes in part.
  Over-segmentation: the share of ground-truth planes overlapped in part by two or more
  predictions. Missed: the share of ground-truth planes overlapped in part by no
  prediction, or, matched by none, by exactly one prediction that overlaps no other
  ground-truth plane in part. Noise: the same with the sides swapped, over the predicted
  planes.

Everything is O(N log N) in the points plus the non-empty cells of the table.
"""

from __future__ import annotations

import numpy as np

__all__ = ['PART_IOU', 'PLANE_IOU', 'PLANE_METRICS', 'UNSEGMENTED', 'plane_scores']

UNSEGMENTED = 0
"""The label of points on no plane (EVOPS's ``UNSEGMENTED_LABEL``)."""
PLANE_IOU = 0.75
"""A predicted plane matches a ground-truth one at this IoU (EVOPS's ``IOU_THRESHOLD_FULL``)."""
PART_IOU = 0.2
"""Two planes overlap in part at this IoU (EVOPS's ``IOU_THRESHOLD_PART``)."""
#: The keys :func:`plane_scores` returns, in the order tables show them.
PLANE_METRICS = ('precision', 'recall', 'f', 'pq', 'under_seg', 'over_seg', 'missed', 'noise')


def plane_scores(pred: np.ndarray, gt: np.ndarray, iou_threshold: float = PLANE_IOU,
                 part_threshold: float = PART_IOU) -> dict[str, float]:
    """
    Return EVOPS's plane-level metrics of the labeling ``pred`` against ``gt``.

    Parameters
    ----------
    pred, gt : (N,) integer labels of the same points; 0 is unsegmented.
    iou_threshold : IoU at which two planes match (EVOPS: 0.75).
    part_threshold : IoU at which two planes overlap in part (EVOPS: 0.2).

    Returns
    -------
    ``{'precision', 'recall', 'f', 'pq', 'under_seg', 'over_seg', 'missed', 'noise'}``, each in
    [0, 1]; a ratio over no planes is 0, as in EVOPS.

    """
    pred, gt = np.asarray(pred), np.asarray(gt)
    if pred.ndim != 1 or gt.ndim != 1 or pred.shape != gt.shape:
        raise ValueError(f'pred and gt must be (N,) label arrays of one length, got shapes '
                         f'{pred.shape} and {gt.shape}')
    if not (np.issubdtype(pred.dtype, np.integer) and np.issubdtype(gt.dtype, np.integer)):
        raise ValueError(f'labels must be integers, got {pred.dtype} and {gt.dtype}')
    if not (0.0 < part_threshold <= iou_threshold <= 1.0):
        raise ValueError(f'need 0 < part_threshold <= iou_threshold <= 1, got {part_threshold}'
                         f' and {iou_threshold}')
    pred_values, pred_index, pred_size = np.unique(pred, return_inverse=True,
                                                   return_counts=True)
    gt_values, gt_index, gt_size = np.unique(gt, return_inverse=True, return_counts=True)
    cell, count = np.unique(pred_index.astype(np.int64) * len(gt_values) + gt_index,
                            return_counts=True)
    p, g = np.divmod(cell, len(gt_values))  # table cells, ordered by pred then gt label
    planes = (pred_values[p] != UNSEGMENTED) & (gt_values[g] != UNSEGMENTED)
    p, g, count = p[planes], g[planes], count[planes]
    iou = count / (pred_size[p] + gt_size[g] - count)
    pred_planes = np.flatnonzero(pred_values != UNSEGMENTED)
    gt_planes = np.flatnonzero(gt_values != UNSEGMENTED)
    n_pred, n_gt = len(pred_planes), len(gt_planes)

    full = iou >= iou_threshold
    # TP: each ground-truth plane in label order takes the first unused prediction that
    # matches it (EVOPS's __calc_tp); at a threshold above 0.5 a match is unique anyway.
    used: set[int] = set()
    taken_gt: set[int] = set()
    for k in np.flatnonzero(full)[np.lexsort((p[full], g[full]))]:
        if int(g[k]) in taken_gt or int(p[k]) in used:
            continue
        taken_gt.add(int(g[k]))
        used.add(int(p[k]))
    tp = len(used)
    precision = tp / n_pred if n_pred else 0.0
    recall = tp / n_gt if n_gt else 0.0
    f = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    # PQ: each prediction's first ground-truth plane (label order) at the threshold (__mean).
    first = np.flatnonzero(full)
    first = first[np.r_[True, p[first][1:] != p[first][:-1]]] if len(first) else first
    mean_iou = float(iou[first].mean()) if len(first) else 0.0

    part = iou >= part_threshold
    part_of_pred = np.bincount(p[part], minlength=len(pred_values))
    part_of_gt = np.bincount(g[part], minlength=len(gt_values))
    full_of_pred = np.bincount(p[full], minlength=len(pred_values))
    full_of_gt = np.bincount(g[full], minlength=len(gt_values))
    # The one partner of a plane with exactly one part overlap (its only part cell).
    only = part & (part_of_pred[p] == 1) & (part_of_gt[g] == 1)
    lone_pred = np.zeros(len(pred_values), bool)
    lone_pred[p[only]] = True  # its one partner overlaps nothing else in part either
    lone_gt = np.zeros(len(gt_values), bool)
    lone_gt[g[only]] = True
    noise = (part_of_pred[pred_planes] == 0) | (
        lone_pred[pred_planes] & (full_of_pred[pred_planes] == 0))
    missed = (part_of_gt[gt_planes] == 0) | (lone_gt[gt_planes] & (full_of_gt[gt_planes] == 0))
    return {
        'precision': float(precision),
        'recall': float(recall),
        'f': float(f),
        'pq': float(mean_iou * f),
        'under_seg': float(np.count_nonzero(part_of_pred[pred_planes] > 1) / n_pred)
        if n_pred else 0.0,
        'over_seg': float(np.count_nonzero(part_of_gt[gt_planes] > 1) / n_gt) if n_gt else 0.0,
        'missed': float(np.count_nonzero(missed) / n_gt) if n_gt else 0.0,
        'noise': float(np.count_nonzero(noise) / n_pred) if n_pred else 0.0,
    }
