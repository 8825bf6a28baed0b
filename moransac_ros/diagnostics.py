"""
The segmenter's health on ``/diagnostics`` (diagnostic_msgs/DiagnosticArray).

:class:`PipelineStats` counts frames and keeps the latencies of a sliding window (receipt of
the completing image to the clouds published); :func:`diagnostic_array` turns a snapshot into
one :class:`DiagnosticStatus` whose values are plain numbers, so dashboards, ``ros2 topic
echo /diagnostics`` and the soak benchmark read the same figures.

It also keeps the outcome of every frame of the last :data:`REJECT_WINDOW_S` seconds (segmented
or rejected, with the last reason): the status is WARN when some of them were rejected and
ERROR when all were, so a camera sending only malformed frames does not read "waiting".
"""

from __future__ import annotations

import os
import threading
import time
from collections import deque
from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_msgs.msg import Header

__all__ = ['DROP_WARN_FRACTION', 'REJECT_WINDOW_S', 'PipelineStats', 'Snapshot',
           'diagnostic_array', 'rss_mb']

DROP_WARN_FRACTION = 0.9
"""A window in which more than this share of the paired frames was dropped reports WARN:
dropping is how the node keeps latency at one frame under load, but nearly all means the
camera rate is far beyond what this machine segments."""

REJECT_WINDOW_S = 10.0
"""Frames whose outcome (segmented or rejected) decides the WARN / ERROR on rejections: those
of the last this many seconds."""

_PAGE_BYTES = os.sysconf('SC_PAGE_SIZE') if hasattr(os, 'sysconf') else 4096


def rss_mb() -> float:
    """Return this process's resident memory in MiB (Linux ``/proc``; 0 where unavailable)."""
    try:
        with open('/proc/self/statm') as statm:
            return int(statm.read().split()[1]) * _PAGE_BYTES / 2**20
    except (OSError, IndexError, ValueError):
        return 0.0


@dataclass(frozen=True)
class Snapshot:
    """Totals since start, and the last window (``window_s`` long)."""

    paired: int
    segmented: int
    dropped: int
    malformed: int
    unpaired: int
    pending_images: int
    failed: int
    window_s: float
    window_paired: int
    window_segmented: int
    window_dropped: int
    latency_ms_median: float
    latency_ms_max: float
    rss_mb: float
    recent_frames: int = 0
    recent_rejected: int = 0
    last_rejection: str = ''
    recent_window_s: float = REJECT_WINDOW_S


class PipelineStats:
    """Thread-safe frame counters and a window of latencies; :meth:`snapshot` rolls it."""

    def __init__(self, window: int = 1000, reject_window_s: float = REJECT_WINDOW_S) -> None:
        self._lock = threading.Lock()
        self._latencies: deque[float] = deque(maxlen=window)
        self._window_start = time.monotonic()
        self._last = (0, 0, 0)
        self._reject_window_s = reject_window_s
        self._outcomes: deque[tuple[float, bool]] = deque()  # (monotonic s, rejected)
        self._last_rejection = ''

    def accepted(self) -> None:
        """Record a frame segmented and published."""
        self._outcome(False)

    def rejected(self, reason: str) -> None:
        """Record a frame rejected (malformed, or failed inside segmentation) and why."""
        self._outcome(True, reason)

    def _outcome(self, rejected: bool, reason: str = '') -> None:
        now = time.monotonic()
        with self._lock:
            self._outcomes.append((now, rejected))
            self._last_rejection = reason or self._last_rejection
            self._prune(now)

    def _prune(self, now: float) -> None:
        while self._outcomes and self._outcomes[0][0] < now - self._reject_window_s:
            self._outcomes.popleft()

    def latency(self, seconds: float) -> None:
        """Record one frame's receipt-to-publish time."""
        with self._lock:
            self._latencies.append(seconds)

    def snapshot(self, paired: int, segmented: int, dropped: int, malformed: int,
                 unpaired: int, pending_images: int, failed: int = 0) -> Snapshot:
        """Return the figures now; the window restarts."""
        with self._lock:
            latencies = sorted(self._latencies)
            self._latencies.clear()
            now = time.monotonic()
            window_s, self._window_start = now - self._window_start, now
            last, self._last = self._last, (paired, segmented, dropped)
            self._prune(now)
            recent = len(self._outcomes)
            recent_rejected = sum(rejected for _, rejected in self._outcomes)
            reason = self._last_rejection
        median = latencies[len(latencies) // 2] * 1e3 if latencies else 0.0
        return Snapshot(paired, segmented, dropped, malformed, unpaired, pending_images, failed,
                        window_s, paired - last[0], segmented - last[1], dropped - last[2],
                        median, latencies[-1] * 1e3 if latencies else 0.0, rss_mb(),
                        recent, recent_rejected, reason, self._reject_window_s)


def diagnostic_array(snapshot: Snapshot, header: Header, name: str = 'moransac: segmenter',
                     hardware_id: str = 'segmenter') -> DiagnosticArray:
    """
    One status of ``snapshot``.

    ERROR once a frame failed inside segmentation (a bug) or when every frame of the last
    ``recent_window_s`` was rejected; WARN when some of them were, or when nearly every frame
    of the window was dropped; else OK. A rejection's message ends with the last reason.
    """
    s = snapshot
    drop_share = s.window_dropped / s.window_paired if s.window_paired else 0.0
    recent = f'{s.recent_frames} frames of the last {s.recent_window_s:g} s'
    if s.failed:
        level, message = DiagnosticStatus.ERROR, (
            f'{s.failed} frames failed inside segmentation (see the node log)')
    elif s.recent_frames and s.recent_rejected == s.recent_frames:
        level, message = DiagnosticStatus.ERROR, (
            f'all {recent} rejected; last: {s.last_rejection}')
    elif s.recent_rejected:
        level, message = DiagnosticStatus.WARN, (
            f'{s.recent_rejected} of {recent} rejected; last: {s.last_rejection}')
    elif s.window_paired and drop_share > DROP_WARN_FRACTION:
        level, message = DiagnosticStatus.WARN, (
            f'dropping {drop_share:.0%} of frames: the camera outpaces segmentation')
    else:
        level, message = DiagnosticStatus.OK, (
            f'{s.window_segmented} of {s.window_paired} frames segmented in '
            f'{s.window_s:.1f} s' if s.window_paired else 'waiting for frames')
    values = {
        'frames_paired': s.paired, 'frames_segmented': s.segmented,
        'frames_dropped': s.dropped, 'frames_malformed': s.malformed,
        'frames_failed': s.failed,
        'images_unpaired': s.unpaired, 'images_pending': s.pending_images,
        'window_s': round(s.window_s, 3), 'window_paired': s.window_paired,
        'window_segmented': s.window_segmented, 'window_dropped': s.window_dropped,
        'latency_ms_median': round(s.latency_ms_median, 1),
        'latency_ms_max': round(s.latency_ms_max, 1), 'rss_mb': round(s.rss_mb, 1),
        'recent_window_s': s.recent_window_s, 'recent_frames': s.recent_frames,
        'recent_rejected': s.recent_rejected,
    }
    status = DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    return DiagnosticArray(header=header, status=[status])
