"""The segmenter's /diagnostics status: counts, window, latency, the WARN rule."""

from __future__ import annotations

from std_msgs.msg import Header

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
