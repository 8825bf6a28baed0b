"""
End-to-end benchmark of the segmenter over DDS: image in to clusters out, at 640x480.

    python -m moransac_ros.bench --method o3d-patches --json out/bench_ros.json

The segmenter runs as its installed executable; this process publishes the lab frames
(colour ``rgb8``, aligned depth ``16UC1``, camera_info, reliable as the RealSense driver)
and listens to ``/moransac/clusters`` on the same clock.

* latency: ``--latency-frames`` frames, one every ``--latency-period`` seconds (no queueing);
  latency = arrival of the cloud with a frame's stamp - the moment its colour was published.
* 30 Hz: frames at ``--rate`` Hz for ``--seconds``; dropped = frames sent - clouds out (the
  latest-frame slot keeps only the newest frame while the worker is busy).

The results are one JSON object on stdout; dated progress lines go to stderr (``--quiet``
silences them): the node start, each latency frame's cloud, the burst.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
from sensor_msgs.msg import CameraInfo, Image, PointCloud2
from std_msgs.msg import Header

from moransac_core.io.bag import RgbdTopics
from moransac_core.io.datasets import DEMO_FRAMES
from moransac_ros.conversions import ns_to_stamp, numpy_to_image, stamp_to_ns
from moransac_ros.qos import input_qos
from moransac_ros.tools.demo import lab_frames
from moransac_ros.tools.harness import NodeProcess, Probe, Progress, Received

__all__ = ['CLUSTERS', 'Feeder', 'machine', 'main', 'run']

CLUSTERS = '/moransac/clusters'


class Feeder:
    """Publishes the lab frames as a camera would, from the probe's node."""

    def __init__(self, probe: Probe, topics: RgbdTopics | None = None) -> None:
        topics = topics or RgbdTopics()
        self.frames = []
        for _, frame in lab_frames(DEMO_FRAMES):
            color = numpy_to_image(frame.rgb, 'rgb8')
            depth = numpy_to_image(np.round(frame.depth_m * 1000).astype(np.uint16), '16UC1')
            info = CameraInfo(height=frame.shape[0], width=frame.shape[1],
                              k=frame.K.reshape(-1).tolist(), distortion_model='plumb_bob')
            self.frames.append((color, depth, info))
        qos = input_qos('reliable')
        qos.depth = 5
        node = probe.node
        self._color = node.create_publisher(Image, topics.color, qos)
        self._depth = node.create_publisher(Image, topics.depth, qos)
        self._info = node.create_publisher(CameraInfo, topics.camera_info, qos)
        self.frame_id = topics.frame_id
        self.sent: dict[int, float] = {}

    def publish(self, index: int) -> int:
        """Publish frame ``index`` (cycling) with a fresh stamp; return the stamp (ns)."""
        color, depth, info = self.frames[index % len(self.frames)]
        stamp_ns = time.time_ns()
        header = Header(stamp=ns_to_stamp(stamp_ns), frame_id=self.frame_id)
        for msg in (info, color, depth):
            msg.header = header
        self._info.publish(info)
        self.sent[stamp_ns] = time.monotonic()
        self._color.publish(color)
        self._depth.publish(depth)
        return stamp_ns


def _feed(probe: Probe, feeder: Feeder, count: int, period_s: float, settle_s: float) -> None:
    start = time.monotonic()
    for index in range(count):
        due = start + index * period_s
        while (left := due - time.monotonic()) > 0:
            probe.spin_once(left)  # returns early on a message: no busy loop
        feeder.publish(index)
    probe.spin_for(settle_s)


def _latencies_ms(probe: Probe, feeder: Feeder, stamps: set[int]) -> list[float]:
    out = []
    for record in probe.received[CLUSTERS]:
        stamp = stamp_to_ns(record.msg.header.stamp)
        if stamp in stamps:
            out.append((record.arrived_s - feeder.sent[stamp]) * 1e3)
    return out


def machine() -> str:
    """CPU model, cores and load average, for the record."""
    model = platform.processor() or 'unknown CPU'
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    load = ', '.join(f'{x:.1f}' for x in os.getloadavg())
    return f'{model}, {os.cpu_count()} cores, load average {load} at the end'


def run(args: argparse.Namespace, progress: Progress | None = None) -> dict:
    """Both measurements; returns the results as a dict."""
    progress = progress or Progress()
    domain = int(os.environ.get('ROS_DOMAIN_ID', 10 + os.getpid() % 90))
    params = {'method': args.method, 'pipeline.num_points': args.num_points}
    if args.image_depth is not None:
        topics = RgbdTopics()
        params.update({f'qos_overrides.{t}.subscription.depth': args.image_depth
                       for t in (topics.color, topics.depth)})
    latency_phase = True
    clouds = 0

    def announce(topic: str, record: Received) -> None:
        nonlocal clouds
        clouds += 1
        if latency_phase:
            sent = feeder.sent.get(stamp_to_ns(record.msg.header.stamp))
            took = f': {(record.arrived_s - sent) * 1e3:.0f} ms' if sent is not None else ''
            progress(f'latency cloud {clouds}/{args.latency_frames}{took}')

    with Probe({CLUSTERS: PointCloud2}, domain, name='moransac_bench',
               on_message=announce) as probe:
        feeder = Feeder(probe)
        progress(f'starting segmenter (method {args.method}, {args.num_points} points)...')
        segmenter = NodeProcess('segmenter', domain, params=params, log_dir=args.logs)
        try:
            if not segmenter.wait_for_log('warmed up', 120, probe.spin_for):
                raise RuntimeError(f'segmenter did not start:\n{segmenter.log}')
            progress('segmenter warmed up; waiting for DDS discovery...')
            probe.spin_until(lambda: probe.node.count_subscribers(RgbdTopics().color) >= 1, 30)
            probe.spin_for(3.5)  # discovery both ways
            progress(f'latency: {args.latency_frames} frames, one every '
                     f'{args.latency_period:g} s...')
            _feed(probe, feeder, args.latency_frames, args.latency_period, 5.0)
            latency_phase = False
            latency_stamps = set(feeder.sent)
            latencies = _latencies_ms(probe, feeder, latency_stamps)
            before = len(probe.received[CLUSTERS])
            sent_before = len(feeder.sent)
            frames = round(args.rate * args.seconds)
            progress(f'burst: {frames} frames at {args.rate:g} Hz for {args.seconds:g} s...')
            _feed(probe, feeder, frames, 1.0 / args.rate, 8.0)
            burst = set(list(feeder.sent)[sent_before:])
            out = len(probe.received[CLUSTERS]) - before
            burst_latencies = _latencies_ms(probe, feeder, burst)
            progress(f'burst: {out} clouds out of {frames} frames sent')
        finally:
            progress('shutting down the segmenter')
            segmenter.stop()
    counts = [line for line in segmenter.log.splitlines() if 'frames paired' in line]
    result = {
        'method': args.method, 'num_points': args.num_points, 'resolution': '640x480',
        'image_depth': args.image_depth or 1,
        'transports': os.environ.get('FASTDDS_BUILTIN_TRANSPORTS', 'DEFAULT'),
        'latency_frames': args.latency_frames, 'latency_received': len(latencies),
        'latency_ms_median': round(float(np.median(latencies)), 1) if latencies else None,
        'latency_ms_p90': round(float(np.percentile(latencies, 90)), 1) if latencies else None,
        'latency_ms_min': round(float(np.min(latencies)), 1) if latencies else None,
        'rate_hz': args.rate, 'burst_seconds': args.seconds, 'burst_sent': frames,
        'burst_clouds': out, 'burst_dropped': frames - out,
        'burst_latency_ms_median': round(float(np.median(burst_latencies)), 1)
        if burst_latencies else None,
        'segmenter_counts': counts[-1].split(': ', 1)[-1] if counts else '',
        'machine': machine(),
    }
    return result


def main(argv: list[str] | None = None) -> int:
    """``python -m moransac_ros.bench``."""
    parser = argparse.ArgumentParser(prog='python -m moransac_ros.bench',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--method', default='o3d-patches')
    parser.add_argument('--num-points', type=int, default=32768)
    parser.add_argument('--latency-frames', type=int, default=10)
    parser.add_argument('--latency-period', type=float, default=2.5)
    parser.add_argument('--rate', type=float, default=30.0)
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--image-depth', type=int,
                        help='override the keep-last depth (1) of the image subscriptions')
    parser.add_argument('--json', type=Path)
    parser.add_argument('--logs', type=Path, default=Path('out/bench_ros'))
    parser.add_argument('--quiet', action='store_true', help='no progress lines on stderr')
    args = parser.parse_args(argv)
    result = run(args, Progress(quiet=args.quiet))
    text = json.dumps(result, indent=1)
    print(text)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
