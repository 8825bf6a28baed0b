"""Scoring methods over frames: the object purity error end to end, tables and old JSON."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import analytic_frame

from moransac_core.evaluation.report import (
    OBJECT_METRIC,
    evaluate_methods,
    include_report,
    markdown_table,
    report_from_json,
)
from moransac_core.geometry.cloud import Cloud
from moransac_core.inference.frame import PipelineConfig
from moransac_core.inference.segmenter import Segmentation
from moransac_core.io.frames import Frame

VOXELS_M = [0.0, 0.005]


class RelabelledTruth:
    """
    A fake segmenter: the ground-truth plane label of each point's pixel, mapped by ``merge``.

    ``merge`` maps labels onto others, so two segments become one cluster.
    """

    def __init__(self, frame: Frame, name: str, merge: dict[int, int] | None = None) -> None:
        self.name = name
        self.labels = frame.labels.copy()
        for old, new in (merge or {}).items():
            self.labels[self.labels == old] = new

    def segment(self, cloud: Cloud) -> Segmentation:
        labels = self.labels.reshape(-1)[cloud.pixel_index].astype(np.int32)
        return Segmentation(labels, np.zeros((int(labels.max()), 4)))


def _report(frame: Frame, merges: dict[str, dict[int, int]]):
    segmenters = {name: RelabelledTruth(frame, name, merge) for name, merge in merges.items()}
    return evaluate_methods([('analytic', frame)], segmenters, VOXELS_M,
                            PipelineConfig(num_points=6000), progress=False)


def test_merging_two_objects_tops_is_impure_and_the_truth_is_pure() -> None:
    # analytic_frame: table label 1 (object 0), box A's top label 2 (object 1), box B's top
    # label 3 (object 2), at three heights.
    frame = analytic_frame()
    report = _report(frame, {'truth': {}, 'tops merged': {3: 2}, 'table and top': {2: 1}})
    for voxel in VOXELS_M:
        [truth] = report.scores['truth'][voxel]
        [tops] = report.scores['tops merged'][voxel]
        [table] = report.scores['table and top'][voxel]
        assert truth[OBJECT_METRIC] == 0.0
        assert tops[OBJECT_METRIC] > 0.0 and table[OBJECT_METRIC] > 0.0
        # All error sits in the merged cluster, off its majority object: less than half of it.
        assert tops[OBJECT_METRIC] < 0.5 and table[OBJECT_METRIC] < 0.5
    summary = report.summary('tops merged', 0.005)
    assert summary[OBJECT_METRIC] == report.scores['tops merged'][0.005][0][OBJECT_METRIC]
    table_md = markdown_table(report, 0.005)
    assert 'obj purity err ↓' in table_md.splitlines()[2]
    assert '| truth | **0.000** | **1.000** | **1.000** | **0.000** |' in table_md
    assert 'majority object is another one' in table_md
    data = json.loads(json.dumps(report.to_json()))
    assert data['summary']['0.005']['truth'][OBJECT_METRIC] == 0.0
    assert data['per_frame']['tops merged']['0.005'][0][OBJECT_METRIC] > 0.0
    again = report_from_json(data)
    assert again.summary('tops merged', 0.0) == pytest.approx(report.summary('tops merged', 0.0))


def test_frames_without_object_ids_show_a_dash_and_old_json_still_loads() -> None:
    frame = analytic_frame()
    frame.objects = None  # as real frames
    report = _report(frame, {'truth': {}})
    assert OBJECT_METRIC not in report.scores['truth'][0.005][0]
    assert np.isnan(report.summary('truth', 0.005)[OBJECT_METRIC])
    assert '| truth | **0.000** | **1.000** | **1.000** | - |' in markdown_table(report, 0.005)
    data = report.to_json()
    assert data['summary']['0.005']['truth'][OBJECT_METRIC] is None
    json.dumps(data, allow_nan=False)  # no NaN in the JSON
    # A report written before the metric existed, included beside one that has it.
    with_objects = _report(analytic_frame(), {'tops merged': {3: 2}})
    old = json.loads(json.dumps(with_objects.to_json()))
    for voxel in old['voxels_m']:
        for row in old['per_frame']['tops merged'][str(voxel)]:
            del row[OBJECT_METRIC]
        del old['summary'][str(voxel)]['tops merged'][OBJECT_METRIC]
    old_report = report_from_json(old)
    assert np.isnan(old_report.summary('tops merged', 0.005)[OBJECT_METRIC])
    fresh = _report(analytic_frame(), {'truth': {}})
    include_report(fresh, old_report, 'old.json')
    lines = markdown_table(fresh, 0.005).splitlines()
    assert any(line.startswith('| tops merged |') and ' - |' in line for line in lines)
    assert any(line.startswith('| truth |') and '**0.000** | ' in line for line in lines)
