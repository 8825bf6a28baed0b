"""
Plane-segmentation metrics: variation of information, Rand index and segmentation covering.

(The plane-level metrics of the EVOPS benchmark, precision, recall and F at IoU 0.75 and the
rest, are in :mod:`~moransac_core.evaluation.planes`; ``evaluate_labels`` returns both.)

The definitions follow PlaneRCNN's evaluation (NVlabs/planercnn, ``evaluate_utils.py``,
``evaluateMasksTensor``), one of the two sources the MO-RANSAC paper cites for them (with
PlanarRecon). There every pixel
outside all plane masks is gathered into one extra "non-planar" segment, for prediction and
ground truth alike; here label 0 plays that role and is an ordinary label. With ``n_ij`` the
contingency table (``i`` over prediction segments, ``j`` over ground-truth segments),
``a_i = sum_j n_ij``, ``b_j = sum_i n_ij`` and ``N = sum_ij n_ij``:

* VOI, in bits: ``H(P) + H(G) - 2 I(P; G)`` with ``log2``.
* RI: ``1 - ((sum_i a_i^2 + sum_j b_j^2) / 2 - sum_ij n_ij^2) / (N (N - 1) / 2)``, the share of
  point pairs on which both labelings agree (same as ``sklearn.metrics.rand_score``).
* SC, symmetric: the mean of the covering of G by P and of P by G, where the covering of S by
  S' is ``(1 / N) sum_{R in S} |R| max_{R' in S'} IoU(R, R')``.

Two details of PlaneRCNN's tensor code are deliberately not copied: its MI drops cells whose
``p_i q_j`` is below ``1e-8`` (a numerical guard that bites only for tiny segments when N is
large), and its SC weights ``|R|`` are whole-image mask areas while ``N`` counts only valid-depth
pixels (so SC can exceed 1 when depth has holes). Here both use the evaluated points only.

``evaluate_labels`` evaluates image labelings on voxels as the paper does (0.5 cm voxels): valid
pixels are back-projected, each voxel takes the majority label of the prediction and of the
ground truth separately, and the metrics are computed over voxels. Everything is O(N log N).

``object_purity_error`` checks instead whether each predicted cluster stays on one physical
object (synthetic frames carry object ids): the share of clustered points whose cluster's
majority object is another one. ``evaluate_labels`` adds it, on the same voxels, when given an
object-id image.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np
from scipy import sparse

from moransac_core.errors import ConfigError
from moransac_core.evaluation.planes import UNSEGMENTED, plane_scores
from moransac_core.geometry.cloud import backproject, valid_depth_mask

DEFAULT_VOXEL_M = 0.005
IGNORE_LABEL = -1

__all__ = [
    'DEFAULT_VOXEL_M',
    'IGNORE_LABEL',
    'MetricsConfig',
    'contingency_table',
    'evaluate_labels',
    'label_scores',
    'object_purity_error',
    'rand_index',
    'segmentation_covering',
    'variation_of_information',
    'voxel_majority_labels',
]


@dataclass(frozen=True)
class MetricsConfig:
    """
    Settings of the voxel evaluation.

    Attributes
    ----------
    voxel_m : edge of the evaluation voxels in metres (the paper: 0.005); 0 evaluates every
        valid pixel as its own point, without voxelisation.

    """

    voxel_m: float = DEFAULT_VOXEL_M

    def __post_init__(self) -> None:
        _check_voxel_m(self.voxel_m)


def _check_voxel_m(voxel_m: float) -> None:
    if isinstance(voxel_m, bool) or not isinstance(voxel_m, (int, float, np.integer, np.floating)):
        raise ConfigError(f'voxel_m must be a number of metres, got {voxel_m!r}')
    if not np.isfinite(voxel_m) or voxel_m < 0:
        raise ConfigError(f'voxel_m must be finite and >= 0 (0 = no voxels), got {voxel_m}')


def _as_labels(labels: np.ndarray, name: str) -> np.ndarray:
    labels = np.asarray(labels)
    if labels.ndim != 1:
        raise ValueError(f'{name} must be a 1-D label array, got shape {labels.shape}')
    if not (np.issubdtype(labels.dtype, np.integer) or labels.dtype == np.bool_):
        raise ValueError(f'{name} must hold integer labels, got dtype {labels.dtype}')
    return labels


def _check_pair(pred: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pred, gt = _as_labels(pred, 'pred'), _as_labels(gt, 'gt')
    if pred.shape != gt.shape:
        raise ValueError(f'pred {pred.shape} and gt {gt.shape} must have the same length')
    if pred.size == 0:
        raise ValueError('pred and gt are empty: the metrics need at least one point')
    return pred, gt


@dataclass(frozen=True)
class _Table:
    """Non-zero cells of a contingency table and its marginals (all int64)."""

    row: np.ndarray
    col: np.ndarray
    count: np.ndarray
    row_sum: np.ndarray
    col_sum: np.ndarray

    @property
    def total(self) -> int:
        return int(self.row_sum.sum())


def _table(pred: np.ndarray, gt: np.ndarray) -> _Table:
    pred_values, pred_code = np.unique(pred, return_inverse=True)
    gt_values, gt_code = np.unique(gt, return_inverse=True)
    num_gt = len(gt_values)
    cell = pred_code.astype(np.int64) * num_gt + gt_code  # (N,) flat cell index
    cells, count = np.unique(cell, return_counts=True)
    row, col = np.divmod(cells, num_gt)
    row_sum = np.bincount(row, weights=count, minlength=len(pred_values)).astype(np.int64)
    col_sum = np.bincount(col, weights=count, minlength=num_gt).astype(np.int64)
    return _Table(row, col, count.astype(np.int64), row_sum, col_sum)


def contingency_table(pred: np.ndarray, gt: np.ndarray) -> sparse.csr_matrix:
    """
    Return the sparse contingency table of two labelings of the same N points.

    Parameters
    ----------
    pred, gt : (N,) integer labels; any values, label 0 and negatives included.

    Returns
    -------
    (P, G) int64 CSR matrix whose entry ``[i, j]`` counts the points with the i-th smallest
    prediction label and the j-th smallest ground-truth label (rows and columns follow
    ``np.unique(pred)`` and ``np.unique(gt)``). O(N log N).

    """
    pred, gt = _check_pair(pred, gt)
    table = _table(pred, gt)
    shape = (len(table.row_sum), len(table.col_sum))
    return sparse.csr_matrix((table.count, (table.row, table.col)), shape=shape, dtype=np.int64)


def _entropy_bits(counts: np.ndarray, total: int) -> float:
    p = counts[counts > 0] / float(total)
    return float(-(p * np.log2(p)).sum())


def _voi(table: _Table) -> float:
    n = table.total
    joint = _entropy_bits(table.count, n)
    # VOI = H(P) + H(G) - 2 I = 2 H(P, G) - H(P) - H(G); clip rounding below zero.
    voi = 2.0 * joint - _entropy_bits(table.row_sum, n) - _entropy_bits(table.col_sum, n)
    return max(voi, 0.0)


def _rand(table: _Table) -> float:
    n = table.total
    if n < 2:
        return 1.0
    # Exact integer arithmetic: with N <= 3e6 every square sum stays far below 2**63.
    disagreements = (
        int((table.row_sum**2).sum()) + int((table.col_sum**2).sum())
    ) / 2 - int((table.count**2).sum())
    return 1.0 - disagreements / (n * (n - 1) / 2)


def _covering_sc(table: _Table) -> float:
    n = table.total
    union = table.row_sum[table.row] + table.col_sum[table.col] - table.count
    iou = table.count / union
    best_for_pred = np.zeros(len(table.row_sum))
    best_for_gt = np.zeros(len(table.col_sum))
    np.maximum.at(best_for_pred, table.row, iou)
    np.maximum.at(best_for_gt, table.col, iou)
    gt_covered = float((best_for_gt * table.col_sum).sum()) / n
    pred_covered = float((best_for_pred * table.row_sum).sum()) / n
    return 0.5 * (gt_covered + pred_covered)


def variation_of_information(pred: np.ndarray, gt: np.ndarray) -> float:
    """
    Return the variation of information ``H(P) + H(G) - 2 I(P; G)`` in bits (log2).

    ``pred`` and ``gt`` are (N,) integer labels of the same points; 0 is an ordinary label.
    0 for identical partitions, larger is worse; symmetric in its arguments.
    """
    return _voi(_table(*_check_pair(pred, gt)))


def rand_index(pred: np.ndarray, gt: np.ndarray) -> float:
    """
    Return the Rand index: the share of the ``N (N - 1) / 2`` point pairs the labelings agree on.

    Agreement means both labelings put the pair in one segment, or both split it. Equals
    ``sklearn.metrics.rand_score``; 1.0 when N < 2. ``pred``, ``gt``: (N,) integer labels.
    """
    return _rand(_table(*_check_pair(pred, gt)))


def segmentation_covering(pred: np.ndarray, gt: np.ndarray) -> float:
    """
    Return the symmetric segmentation covering, as PlaneRCNN's ``evaluateMasksTensor``.

    ``0.5 * (C(G by P) + C(P by G))`` with ``C(S by S') = (1/N) sum_{R in S} |R| max_{R' in S'}
    IoU(R, R')`` over the N points of ``pred`` and ``gt`` ((N,) integer labels). In [0, 1],
    1 only for identical partitions.
    """
    return _covering_sc(_table(*_check_pair(pred, gt)))


def label_scores(pred: np.ndarray, gt: np.ndarray) -> dict[str, float]:
    """Return ``{'voi', 'ri', 'sc'}`` of two (N,) labelings from one contingency table."""
    table = _table(*_check_pair(pred, gt))
    return {'voi': _voi(table), 'ri': _rand(table), 'sc': _covering_sc(table)}


def object_purity_error(pred: np.ndarray, objects: np.ndarray) -> float:
    """
    Return the share of clustered points whose cluster's majority object is another object.

    Parameters
    ----------
    pred : (N,) integer cluster labels; points with a label > 0 are clustered (0 = unassigned
        and negative labels are not clusters and are left out).
    objects : (N,) integer object ids of the same points; a negative id is unknown and left
        out. Every id >= 0 is an object, 0 included: in synthetic frames 0 is the table (with
        the floor and the wall), and a cluster that spans the table and a box top is as wrong
        as one spanning two boxes, so the table counts as one more object.

    Returns
    -------
    ``wrong / total`` in [0, 1): ``total`` counts the clustered points with a known object id,
    ``wrong`` those among them whose object differs from the majority object of their
    cluster (ties do not change the count). 0 when every cluster lies on one object, and 0.0
    when no point is clustered with a known object (no point sits in a wrong cluster). Lower
    is better. O(N log N).

    """
    pred, objects = _as_labels(pred, 'pred'), _as_labels(objects, 'objects')
    if pred.shape != objects.shape:
        raise ValueError(f'pred {pred.shape} and objects {objects.shape} must have the same '
                         'length')
    keep = (pred > 0) & (objects >= 0)
    if not keep.any():
        return 0.0
    table = _table(pred[keep], objects[keep])
    majority = np.zeros(len(table.row_sum), np.int64)  # (P,) points on each majority object
    np.maximum.at(majority, table.row, table.count)
    return float(table.total - int(majority.sum())) / table.total


def _voxel_ids(xyz: np.ndarray, voxel_m: float) -> np.ndarray:
    """Return (N,) int64 compact ids of the ``voxel_m`` cells (grid anchored at the origin)."""
    cell = np.floor(xyz.astype(np.float64) / voxel_m).astype(np.int64)  # (N, 3)
    cell -= cell.min(axis=0)
    extent = cell.max(axis=0) + 1
    if np.all(extent < 2**21):
        key = (cell[:, 0] << 42) | (cell[:, 1] << 21) | cell[:, 2]
        _, ids = np.unique(key, return_inverse=True)
    else:  # a cloud more than 2**21 voxels across: slower row-wise unique
        _, ids = np.unique(cell, axis=0, return_inverse=True)
    return cast(np.ndarray, ids.reshape(-1).astype(np.int64))


def _majority(voxel: np.ndarray, labels: np.ndarray) -> np.ndarray:
    values, code = np.unique(labels, return_inverse=True)
    pair = voxel * len(values) + code.reshape(-1)
    pairs, count = np.unique(pair, return_counts=True)  # sorted by voxel, then label
    pair_voxel, pair_label = np.divmod(pairs, len(values))
    starts = np.flatnonzero(np.r_[True, pair_voxel[1:] != pair_voxel[:-1]])  # (M,)
    best = np.maximum.reduceat(count, starts)  # (M,) largest count per voxel
    winner = np.flatnonzero(count == best[pair_voxel])
    # The first winner of each voxel has the smallest label among its tied counts.
    first = winner[np.r_[True, pair_voxel[winner[1:]] != pair_voxel[winner[:-1]]]]
    return values[pair_label[first]]


def voxel_majority_labels(
    xyz: np.ndarray,
    labels: np.ndarray | Sequence[np.ndarray],
    voxel_m: float = DEFAULT_VOXEL_M,
) -> np.ndarray:
    """
    Voxelise points and give every occupied voxel the majority label of its points.

    Parameters
    ----------
    xyz : (N, 3) points in metres; voxels are the cells ``floor(xyz / voxel_m)``.
    labels : (N,) integer labels, or K such arrays as a (K, N) array or a sequence; each is
        voted on separately (a voxel's prediction and ground-truth majorities are independent).
    voxel_m : voxel edge in metres; 0 keeps every point as its own voxel.

    Returns
    -------
    (M,) labels for one input array, or (K, M) for several, M the number of occupied voxels in
    a fixed order shared by all K rows (cells sorted by x, then y, then z index). Ties go to
    the smallest label. O(N log N).

    """
    _check_voxel_m(voxel_m)
    xyz = np.asarray(xyz)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f'xyz must be (N, 3), got shape {xyz.shape}')
    if not np.isfinite(xyz).all():
        raise ValueError('xyz contains NaN or infinite coordinates')
    single = isinstance(labels, np.ndarray) and labels.ndim == 1
    rows: list[np.ndarray] = [cast(np.ndarray, labels)] if single else list(labels)
    if not rows:
        raise ValueError('labels is empty: pass (N,) labels or a list of them')
    rows = [_as_labels(row, f'labels[{k}]') for k, row in enumerate(rows)]
    for k, row in enumerate(rows):
        if len(row) != len(xyz):
            raise ValueError(f'labels[{k}] has {len(row)} entries for {len(xyz)} points')
    if len(xyz) == 0:
        empty = np.zeros(0, rows[0].dtype)
        return empty if single else np.stack([empty] * len(rows))
    if voxel_m == 0:
        voxel = np.arange(len(xyz), dtype=np.int64)
    else:
        voxel = _voxel_ids(xyz, float(voxel_m))
    out = [_majority(voxel, row) for row in rows]
    return out[0] if single else np.stack(out)


def evaluate_labels(
    pred_image: np.ndarray,
    gt_image: np.ndarray,
    depth_m: np.ndarray,
    K: np.ndarray,
    voxel_m: float = DEFAULT_VOXEL_M,
    objects_image: np.ndarray | None = None,
) -> dict[str, float]:
    """
    Score a predicted plane labeling against ground truth on voxels, as in the paper.

    Parameters
    ----------
    pred_image, gt_image : (H, W) integer plane labels. 0 (non-planar) is one ordinary segment
        in both; ground-truth pixels labelled -1 are left out (prediction -1 is a label).
    depth_m : (H, W) depth in metres; pixels with 0, NaN or negative depth are left out.
    K : (3, 3) intrinsics used to back-project the valid pixels to the camera frame.
    voxel_m : voxel edge in metres (paper: 0.005; the voxel-size sweep varies it); 0 scores
        every valid pixel instead.
    objects_image : optional (H, W) integer object ids (synthetic frames' ``objects``; 0 =
        the table, floor and wall, negative = unknown).

    Returns
    -------
    ``{'voi': bits, 'ri': Rand index, 'sc': symmetric covering}`` over the occupied voxels,
    each voxel carrying the majority prediction and the majority ground-truth label of its
    points (taken separately), and the plane-level metrics of the EVOPS benchmark on the same
    voxels (:func:`~moransac_core.evaluation.planes.plane_scores`: ``precision``, ``recall``,
    ``f`` at IoU 0.75, ``pq``, ``under_seg``, ``over_seg``, ``missed``, ``noise``), with
    ground-truth 0 (non-planar) and a prediction's 0 and -1 unsegmented. With ``objects_image``
    also ``'object_purity_err'``: :func:`object_purity_error` over the same voxels, each with
    the majority object id of its points (voxels whose majority prediction is 0 or whose
    majority id is unknown are left out); the votes are separate, so a voxel straddling two
    objects can pair a cluster with the other object and a perfect labeling score a little
    above 0 (pixels: exactly 0).
    Raises ValueError when no pixel is left to score.

    """
    _check_voxel_m(voxel_m)
    pred_image, gt_image = np.asarray(pred_image), np.asarray(gt_image)
    depth_m, K = np.asarray(depth_m), np.asarray(K, dtype=np.float64)
    if depth_m.ndim != 2:
        raise ValueError(f'depth_m must be (H, W), got shape {depth_m.shape}')
    images = [('pred_image', pred_image), ('gt_image', gt_image)]
    if objects_image is not None:
        objects_image = np.asarray(objects_image)
        images.append(('objects_image', objects_image))
    for name, image in images:
        if image.shape != depth_m.shape:
            raise ValueError(f'{name} shape {image.shape} does not match depth {depth_m.shape}')
    if K.shape != (3, 3):
        raise ValueError(f'K must be (3, 3), got shape {K.shape}')
    keep = valid_depth_mask(depth_m) & (gt_image != IGNORE_LABEL)
    pixel_index = np.flatnonzero(keep.reshape(-1))
    if len(pixel_index) == 0:
        raise ValueError('no pixel with valid depth and a ground-truth label to score')
    pred = _as_labels(pred_image.reshape(-1)[pixel_index], 'pred_image')
    gt = _as_labels(gt_image.reshape(-1)[pixel_index], 'gt_image')
    xyz = backproject(depth_m, K, pixel_index)
    if objects_image is None:
        voxel_pred, voxel_gt = voxel_majority_labels(xyz, [pred, gt], voxel_m)
        return {**label_scores(voxel_pred, voxel_gt), **_plane_level(voxel_pred, voxel_gt)}
    objects = _as_labels(objects_image.reshape(-1)[pixel_index], 'objects_image')
    voxel_pred, voxel_gt, voxel_objects = voxel_majority_labels(xyz, [pred, gt, objects],
                                                                voxel_m)
    scores = {**label_scores(voxel_pred, voxel_gt), **_plane_level(voxel_pred, voxel_gt)}
    scores['object_purity_err'] = object_purity_error(voxel_pred, voxel_objects)
    return scores


def _plane_level(voxel_pred: np.ndarray, voxel_gt: np.ndarray) -> dict[str, float]:
    """EVOPS's plane-level metrics on the voxels; a prediction's -1 (unassigned) is unsegmented."""
    return plane_scores(np.where(voxel_pred < 0, UNSEGMENTED, voxel_pred), voxel_gt)
