"""The segmenter's /diagnostics status: counts, window, latency, the WARN and ERROR rules."""

from __future__ import annotations

import os
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from helpers import analytic_frame, feed_segmenter, in_process_segmenter
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header

from moransac_ros.conversions import numpy_to_image
from moransac_ros.diagnostics import (
    DROP_WARN_FRACTION,
    PipelineStats,
    diagnostic_array,
    rss_mb,
)


def _values(array) -> dict[str, float]:
    return {kv.key: float(kv.value) for kv in array.status[0].values}


def test_window_counts_and_latency() -> None:
    stats = PipelineStats()
    for seconds in (0.1, 0.3, 0.2):
        stats.latency(seconds)
    first = stats.snapshot(paired=10, segmented=3, dropped=7, malformed=0, unpaired=1,
                           pending_images=2)
    assert (first.window_paired, first.window_segmented, first.window_dropped) == (10, 3, 7)
    assert first.latency_ms_median == 200.0 and first.latency_ms_max == 300.0
    second = stats.snapshot(paired=14, segmented=5, dropped=9, malformed=1, unpaired=1,
                            pending_images=0)
    assert (second.window_paired, second.window_segmented, second.window_dropped) == (4, 2, 2)
    assert second.latency_ms_median == 0.0  # nothing segmented since the first snapshot
    values = _values(diagnostic_array(second, Header()))
    assert values['frames_paired'] == 14 and values['frames_malformed'] == 1
    assert values['window_dropped'] == 2 and values['rss_mb'] > 10


def test_warn_only_when_nearly_every_frame_is_dropped() -> None:
    stats = PipelineStats()
    dropped = int(100 * DROP_WARN_FRACTION)
    ok = diagnostic_array(stats.snapshot(100, 100 - dropped, dropped, 0, 0, 0), Header())
    assert ok.status[0].level == ok.status[0].OK
    stats = PipelineStats()
    warn = diagnostic_array(stats.snapshot(100, 2, 98, 0, 0, 0), Header())
    assert warn.status[0].level == warn.status[0].WARN
    assert 'dropping 98% of frames' in warn.status[0].message
    idle = diagnostic_array(PipelineStats().snapshot(0, 0, 0, 0, 0, 0), Header())
    assert idle.status[0].level == idle.status[0].OK
    assert idle.status[0].message == 'waiting for frames'
    assert rss_mb() > 10  # this Python process
    failed = diagnostic_array(PipelineStats().snapshot(5, 4, 0, 0, 0, 0, failed=1), Header())
    assert failed.status[0].level == failed.status[0].ERROR
    assert _values(failed)['frames_failed'] == 1


def test_rejections_of_the_recent_window_warn_then_error() -> None:
    stats = PipelineStats(reject_window_s=10.0)
    for _ in range(3):
        stats.accepted()
    stats.rejected('unsupported image encoding yuv422')
    warn = diagnostic_array(stats.snapshot(4, 3, 0, 1, 0, 0), Header())
    assert warn.status[0].level == DiagnosticStatus.WARN
    assert '1 of 4 frames of the last 10 s rejected' in warn.status[0].message
    assert warn.status[0].message.endswith('last: unsupported image encoding yuv422')
    assert (_values(warn)['recent_frames'], _values(warn)['recent_rejected']) == (4, 1)
    only_bad = PipelineStats(reject_window_s=10.0)
    for reason in ('no camera_info received yet', 'depth 4x4 does not match colour 64x48'):
        only_bad.rejected(reason)
    error = diagnostic_array(only_bad.snapshot(2, 0, 0, 2, 0, 0), Header())
    assert error.status[0].level == DiagnosticStatus.ERROR
    assert error.status[0].message == ('all 2 frames of the last 10 s rejected; last: depth 4x4 '
                                       'does not match colour 64x48')


def test_rejections_age_out_of_the_window() -> None:
    stats = PipelineStats(reject_window_s=0.2)
    stats.rejected('bad')
    time.sleep(0.3)
    stats.accepted()
    ok = diagnostic_array(stats.snapshot(2, 1, 0, 1, 0, 0), Header())
    assert ok.status[0].level == DiagnosticStatus.OK
    assert _values(ok)['recent_rejected'] == 0 and _values(ok)['frames_malformed'] == 1


def _messages(frame) -> tuple[Image, Image, CameraInfo]:
    color = numpy_to_image(frame.rgb, 'rgb8')
    depth = numpy_to_image(np.round(frame.depth_m * 1000).astype(np.uint16), '16UC1')
    info = CameraInfo(height=frame.shape[0], width=frame.shape[1],
                      k=frame.K.reshape(-1).tolist())
    return color, depth, info


_feed = feed_segmenter


def _segmenter(offset: int):
    """An in-process segmenter (ransac, 4000 points, no periodic status) on its own domain."""
    return in_process_segmenter(10 + (os.getpid() * 7 + offset) % 90,
                                'diagnostics_period_s:=0.0')


def test_segmenter_status_is_error_when_every_frame_is_malformed() -> None:
    with _segmenter(63) as node:
        frame = analytic_frame(48, 64)
        for stamp in (1, 2, 3):
            color, depth, info = _messages(frame)
            color.encoding = 'yuv422'
            _feed(node, stamp, color, depth, info)
        status = node.diagnostics().status[0]
        assert status.level == DiagnosticStatus.ERROR, status.message
        assert 'all 3 frames of the last 10 s rejected' in status.message
        assert status.message.endswith("colour image must be rgb8 or bgr8, got 'yuv422'")
        values = {kv.key: float(kv.value) for kv in status.values}
        assert (values['frames_malformed'], values['recent_rejected']) == (3, 3)
        _feed(node, 4, *_messages(frame))
        status = node.diagnostics().status[0]
        assert status.level == DiagnosticStatus.WARN, status.message
        assert '3 of 4 frames of the last 10 s rejected' in status.message


def test_pipeline_seed_set_at_run_time_reaches_the_segmenter() -> None:
    from rclpy.parameter import Parameter

    with _segmenter(64) as node:
        assert node._segmenter.seed == node._pipeline.seed
        result = node.set_parameters([Parameter('pipeline.seed', value=7)])[0]
        assert result.successful, result.reason
        assert node._segmenter.seed == 7 and node._pipeline.seed == 7
