"""
The long ROS tools' progress lines (:class:`moransac_ros.tools.harness.Progress`), the soak's
per-window line, and one small run of ``python -m moransac_ros.demo`` over real DDS: it prints
dated progress on stderr and makes its final dry-run ``~/pick`` on the first frame that has a
suction target, not on the last frame.
"""

from __future__ import annotations

import io
import json
import os
import re
from pathlib import Path

import numpy as np
import pytest
from helpers import analytic_frame

from moransac_core.io.frames import Frame, save_frame
from moransac_ros.tools import demo
from moransac_ros.tools.harness import Progress
from moransac_ros.tools.soak import window_line

LINE = re.compile(r'^\[ *\d+\.\d s\] \S')


def test_progress_lines_carry_the_elapsed_time() -> None:
    now = iter([100.0, 100.04, 112.34, 1100.0])
    stream = io.StringIO()
    progress = Progress(stream=stream, clock=lambda: next(now))
    progress('starting segmenter...')
    progress('frame 3/9 segmented')
    progress('done')
    assert stream.getvalue().splitlines() == [
        '[   0.0 s] starting segmenter...', '[  12.3 s] frame 3/9 segmented',
        '[1000.0 s] done']


def test_progress_goes_to_stderr_and_quiet_silences_it(
        capsys: pytest.CaptureFixture[str]) -> None:
    Progress()('to stderr')
    Progress(quiet=True)('never printed')
    out, err = capsys.readouterr()
    assert out == ''
    assert LINE.match(err) and err.rstrip().endswith('to stderr')
    assert 'never printed' not in err


def test_soak_window_line_counts_since_the_previous_window() -> None:
    previous = {'frames_paired': 10.0, 'frames_segmented': 4.0, 'frames_dropped': 6.0}
    status = {'frames_paired': 70.0, 'frames_segmented': 9.0, 'frames_dropped': 60.0,
              'latency_ms_median': 412.4, 'rss_mb': 811.6, 'images_pending': 1.0}
    line = window_line(20.0, 40.0, status, previous, 5)
    assert line == ('window 20-40 s: 60 paired, 5 segmented, 54 dropped, 5 clouds received, '
                    'latency median 412 ms, RSS 812 MiB, 1 images pending')
    assert 'latency median -' in window_line(0, 20, {**status, 'latency_ms_median': 0.0},
                                             None, 0)
    assert 'no diagnostics yet' in window_line(0, 20, None, None, 0)


def _table_only(frame: Frame) -> Frame:
    """``frame`` without its boxes: one flat table, so no cluster qualifies for a pick."""
    rgb = np.broadcast_to(frame.rgb[70, 10], frame.rgb.shape).copy()
    depth = np.full(frame.shape, 0.8, np.float32)
    return Frame(rgb=rgb, depth_m=depth, K=frame.K, name='table')


def test_demo_prints_progress_and_picks_the_first_frame_with_a_target(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    boxes = analytic_frame()
    frames = tmp_path / 'frames'
    frames.mkdir()
    # Sorted by name: no target, the boxes, no target last (where the old pick went).
    save_frame(frames / 'a_table.npz', _table_only(boxes))
    save_frame(frames / 'b_boxes.npz', boxes)
    save_frame(frames / 'c_table.npz', _table_only(boxes))
    monkeypatch.setenv('ROS_DOMAIN_ID', str(10 + (os.getpid() * 11 + 5) % 90))
    out = tmp_path / 'out'
    status = demo.main(['--out', str(out), '--frames', str(frames), '--method', 'ransac',
                        '--period', '2', '--rate', '1'])
    stdout, stderr = capsys.readouterr()
    summary = json.loads((out / 'summary.json').read_text())
    assert status == 0, stderr
    progress = stderr.splitlines()
    assert all(LINE.match(line) for line in progress), stderr
    for stage in ('writing the bag', 'starting segmenter (method ransac)',
                  'segmenter warmed up', 'segmented (1/3 clouds)',
                  'frame b_boxes: grasp pose at', 'replaying frame b_boxes alone',
                  'shutting down the nodes'):
        assert any(stage in line for line in progress), (stage, stderr)
    assert [row['frame'] for row in summary['frames'] if row['grasp']] == ['b_boxes']
    pick = summary['pick_service']
    assert pick['frame'] == 'b_boxes'
    # The dry run tells the truth: the lab camera stood about 0.7 m above its table, the
    # default cell's camera 0.45 m, so the target lies below the workspace and the plan is
    # refused, with its reason (it was once answered "planned").
    assert pick['message'].startswith('dry run: pick of cluster'), pick
    assert pick['success'] == pick['message'].endswith('planned'), pick
    if not pick['success']:
        assert 'refused: ' in pick['message'], pick
    assert 'on frame b_boxes' in stdout and 'dry run' in stdout


def test_the_node_stage_bench_times_every_step_of_the_worker() -> None:
    from moransac_core.inference import MORansacConfig, MORansacSegmenter
    from moransac_core.inference.frame import PipelineConfig
    from moransac_ros.tools.bench_stages import node_stage_times

    segmenter = MORansacSegmenter(MORansacConfig(variant='fps-postprocess', seeds_per_part=8))
    times = node_stage_times([analytic_frame()], segmenter, PipelineConfig(num_points=1024),
                             repeats=1)
    assert list(times)[:2] == ['to_frame', 'cloud']
    assert list(times)[-3:] == ['to_cloud', 'markers', 'node']
    assert all(value >= 0 for value in times.values())
    # One frame, one run: the medians are the values, and the node's time holds every step
    # (the segmenter's own stages inside the pipeline's, between cloud and labels).
    parts = ('to_frame', 'cloud', 'labels', 'to_cloud', 'markers')
    assert times['node'] >= sum(times[key] for key in parts) - 1e-6
