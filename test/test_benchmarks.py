"""``moransac bench`` and the label-free quality measures it reports."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
from helpers import analytic_frame

from moransac_core.cli import main
from moransac_core.evaluation import benchmarks
from moransac_core.evaluation.quality import cluster_quality
from moransac_core.inference import STAGES, MORansacConfig, MORansacSegmenter
from moransac_core.inference.frame import FrameResult, PipelineConfig
from moransac_core.inference.onnx_network import onnxruntime_version
from moransac_core.io.frames import save_frame

# Exact planes of the analytic frame's labels 1..3 (z = 0.8, 0.7, 0.65; normals face the camera).
PLANES = np.array([[0, 0, -1, 0.8], [0, 0, -1, 0.7], [0, 0, -1, 0.65]], float)


def test_within_10mm_counts_labelled_pixels_near_their_plane() -> None:
    frame = analytic_frame()
    exact = cluster_quality(frame, FrameResult(frame.labels, PLANES, 0.0))
    assert exact['within_10mm'] == 1.0 and exact['median_rms_mm'] < 1e-3  # float32 depth
    assert exact['coverage'] == 1.0
    shifted = PLANES.copy()
    shifted[2, 3] += 0.02  # label 3's plane 2 cm off
    result = cluster_quality(frame, FrameResult(frame.labels, shifted, 0.0))
    valid = frame.depth_m > 0
    share_3 = np.mean(frame.labels[valid] == 3)
    assert abs(result['within_10mm'] - (1 - share_3)) < 1e-9
    # At 0.65 m the camera's 3 sigma (3.3 mm) is inside 10 mm: the two bands agree there.
    assert result['within_noise'] == result['within_10mm']
    far = frame.depth_m.copy()
    far[far > 0] += 2.0  # the same scene 2 m farther: 3 sigma(z) = 58-70 mm > 2 cm
    far_frame = dataclasses.replace(frame, depth_m=far)
    moved = PLANES.copy()
    moved[:, 3] += 2.0
    moved[2, 3] += 0.02
    further = cluster_quality(far_frame, FrameResult(frame.labels, moved, 0.0))
    assert further['within_noise'] == 1.0 and abs(further['within_10mm'] - (1 - share_3)) < 1e-9
    unlabelled = frame.labels.copy()
    unlabelled[unlabelled == 1] = 0
    assert cluster_quality(frame, FrameResult(unlabelled, PLANES, 0.0))['coverage'] < 0.7


def test_stage_times_report_every_mo_ransac_stage() -> None:
    segmenter = MORansacSegmenter(MORansacConfig(variant='fps-postprocess', seeds_per_part=8))
    times = benchmarks.stage_times([analytic_frame()], segmenter, PipelineConfig(num_points=512),
                                   repeats=2)
    assert set(times) == {'cloud', *STAGES, 'labels', 'total'}
    assert all(value >= 0 for value in times.values())
    assert times['total'] >= max(v for k, v in times.items() if k != 'total')


def test_merge_scaling_samples_each_size() -> None:
    rows = benchmarks.merge_scaling(
        analytic_frame(), [256, 1024],
        lambda: MORansacSegmenter(MORansacConfig(variant='fps-postprocess', seeds_per_part=8)),
        repeats=1)
    assert [row['points'] for row in rows] == [256, 1024]
    assert all(row['merge_ms'] <= row['total_segment_ms'] for row in rows)


def test_bench_lab_writes_a_row_per_method(tmp_path: Path, capsys) -> None:
    save_frame(tmp_path / 'in' / 'a.npz', analytic_frame())
    (tmp_path / 'in' / 'bad.npz').write_bytes(b'not a frame')
    status = main(['bench', 'lab', '--methods', 'fps-postprocess,ransac', '--frames',
                   str(tmp_path / 'in'), '--num-points', '2048', '--json',
                   str(tmp_path / 'lab.json')])
    assert status == 1  # the bad frame is reported, the good one still measured
    assert 'bad.npz' in capsys.readouterr().err
    rows = json.loads((tmp_path / 'lab.json').read_text())['rows']
    assert [row['method'] for row in rows] == ['fps-postprocess', 'ransac']
    assert all(row['within_10mm'] > 0.9 for row in rows)
    assert rows[0]['planes'] == 3 and rows[0]['coverage'] > 0.95  # table and two box tops


def test_markdown_has_every_rows_keys_and_the_total_last() -> None:
    table = benchmarks.markdown([{'method': 'a', 'cloud': 1.0, 'total': 3.0},
                                 {'method': 'b', 'cloud': 2.0, 'merge': 0.5, 'total': 2.5}])
    header, _, first, second = table.splitlines()
    assert header == '| method | cloud | merge | total |'
    assert first == '| a | 1.000 | - | 3.000 |' and second == '| b | 2.000 | 0.500 | 2.500 |'


def test_bench_grasp_times_each_strategy(tmp_path: Path, capsys) -> None:
    frames = tmp_path / 'frames'
    save_frame(frames / 'a.npz', analytic_frame())
    out = tmp_path / 'grasp.json'
    assert main(['bench', 'grasp', '--frames', str(frames), '--methods', 'fps-postprocess',
                 '--num-points', '4000', '--repeats', '1', '--json', str(out)]) == 0
    rows = json.loads(out.read_text())['rows']
    assert [(r['method'], r['strategy']) for r in rows] == [
        ('fps-postprocess', 'highest_centroid'), ('fps-postprocess', 'seal_aware')]
    assert all(r['with_target'] == 1.0 and 0 < r['ms'] <= r['ms_max'] for r in rows)
    assert '| seal_aware |' in capsys.readouterr().out


def test_bench_precision_times_both_precisions_and_says_what_auto_chose(
        tmp_path: Path, capsys) -> None:
    frames = tmp_path / 'frames'
    save_frame(frames / 'a.npz', analytic_frame())
    out = tmp_path / 'precision.json'
    assert main(['bench', 'precision', '--frames', str(frames), '--methods', 'mo-ransac',
                 '--sizes', '10,3000', '--repeats', '1', '--precision', 'fp32',
                 '--json', str(out)]) == 0
    rows = json.loads(out.read_text())['rows']
    minimum = MORansacSegmenter(MORansacConfig())._network.dpc.min_points
    assert [row['points'] for row in rows] == [minimum, max(minimum, 3000)]
    assert all(row['fp32_ms'] > 0 and row['bf16_ms'] > 0 for row in rows)
    assert all((row['onnxruntime_ms'] is None) == (onnxruntime_version() is None)
               for row in rows)
    assert all(row['runs_in'] == 'fp32' and row['requested'] == 'fp32' for row in rows)
    captured = capsys.readouterr()
    assert '| bf16_ms |' in captured.out
    assert 'network precision fp32 (--precision fp32)' in captured.err


def test_bench_precision_and_merge_refuse_methods_without_the_stage(
        tmp_path: Path, capsys) -> None:
    frames = tmp_path / 'frames'
    save_frame(frames / 'a.npz', analytic_frame())
    assert main(['bench', 'precision', '--frames', str(frames), '--methods',
                 'fps-postprocess']) == 2
    assert 'fps-postprocess: no network to time' in capsys.readouterr().err
    assert main(['bench', 'merge', '--frames', str(frames), '--methods', 'mo-ransac',
                 '--sizes', '100,x']) == 2
    assert '--sizes must be integers' in capsys.readouterr().err


def test_resolution_frames_render_the_same_scene_at_each_size() -> None:
    small = benchmarks.resolution_frames('640x480', 1)[0]
    wide = benchmarks.resolution_frames('1280x720', 1)[0]
    assert small.shape == (480, 640) and wide.shape == (720, 1280)
    assert wide.K[0, 0] == benchmarks.REALSENSE_RESOLUTIONS['1280x720']
    assert (wide.K[0, 2], wide.K[1, 2]) == (640.0, 360.0)
    # One scene: the depth at the image centre (the same ray) agrees.
    assert abs(float(small.depth_m[240, 320]) - float(wide.depth_m[360, 640])) < 0.01
    try:
        benchmarks.resolution_frames('640-480', 1)
    except ValueError as error:
        assert 'WxH' in str(error)
    else:
        raise AssertionError('a bad resolution was accepted')


def test_bench_stages_at_resolutions_has_a_row_per_method_and_size(tmp_path: Path,
                                                                   capsys) -> None:
    status = main(['bench', 'stages', '--methods', 'o3d-patches', '--resolutions',
                   '320x240,424x240', '--limit', '1', '--repeats', '1', '--num-points', '2048',
                   '--json', str(tmp_path / 'stages.json')])
    assert status == 0
    rows = json.loads((tmp_path / 'stages.json').read_text())['rows']
    assert [(row['method'], row['resolution']) for row in rows] == [
        ('o3d-patches', '320x240'), ('o3d-patches', '424x240')]
    assert all(row['total'] >= row['cloud'] for row in rows)
    assert '| 424x240 |' in capsys.readouterr().out
