"""
Soak benchmark: a bag replayed at 30 Hz into the segmenter for minutes, over DDS.

    python -m moransac_ros.soak --method mo-ransac --rate 30 --seconds 120 --json out/soak.json

The lab frames are written as a bag with ``1 / rate`` between frames and replayed in a loop by
the ``replay`` node; the ``segmenter`` runs as its installed executable and reports on
``/diagnostics`` every second. This process listens to ``/moransac/clusters`` and
``/diagnostics`` and prints, per ``--window`` seconds: frames paired, segmented and dropped,
the node's latency (receipt of the completing image to the clouds published), its resident
memory and the images held unpaired, then the totals. Memory stays bounded, no queue grows
and latency stays flat when the last windows look like the first.

While it runs, dated progress lines go to stderr (``--quiet`` silences them): the bag, the
node starts, one line per window as it ends; the table on stdout comes at the end.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import PointCloud2

from moransac_core.io.bag import write_rgbd_bag
from moransac_core.io.datasets import DEMO_FRAMES
from moransac_ros.tools.bench import machine
from moransac_ros.tools.demo import IMAGE_DEPTH_OVERRIDES, lab_frames
from moransac_ros.tools.harness import NodeProcess, Probe, Progress, Received

__all__ = [
    'CLUSTERS',
    'DIAGNOSTICS',
    'DISCOVERY_S',
    'main',
    'markdown',
    'run',
    'window_line',
    'windows',
]

CLUSTERS = '/moransac/clusters'
DIAGNOSTICS = '/diagnostics'
DISCOVERY_S = 3.5


def _status(msg: DiagnosticArray) -> dict[str, float]:
    return {kv.key: float(kv.value) for kv in msg.status[0].values}


def window_line(from_s: float, to_s: float, status: dict[str, float] | None,
                previous: dict[str, float] | None, clouds: int) -> str:
    """
    Return one progress line for the window ``[from_s, to_s)``.

    One progress line for the window ``[from_s, to_s)``: the counts since ``previous`` (the
    last status of the window before) up to ``status`` (this window's last, None if none came).
    """
    if status is None:
        return f'window {from_s:g}-{to_s:g} s: no diagnostics yet, {clouds} clouds received'
    base = previous or {}

    def delta(key: str) -> int:
        return int(status[key] - base.get(key, 0))

    latency = status['latency_ms_median']  # 0: nothing segmented in the status's window
    return (f'window {from_s:g}-{to_s:g} s: {delta("frames_paired")} paired, '
            f'{delta("frames_segmented")} segmented, {delta("frames_dropped")} dropped, '
            f'{clouds} clouds received, latency median '
            f'{f"{latency:.0f} ms" if latency > 0 else "-"}, RSS {status["rss_mb"]:.0f} MiB, '
            f'{status["images_pending"]:.0f} images pending')


def windows(samples: list[tuple[float, dict[str, float]]], clouds: list[float],
            start_s: float, window_s: float) -> list[dict]:
    """Per-window figures from ``(arrival, diagnostics)`` samples and cloud arrival times."""
    rows: list[dict] = []
    if not samples:
        return rows
    end = samples[-1][0]
    edges = np.arange(start_s, end + 1e-9, window_s)
    previous = None
    for lo, hi in zip(edges, [*edges[1:], end + 1e-9], strict=True):
        inside = [s for t, s in samples if lo <= t < hi]
        if not inside:
            continue
        last = inside[-1]
        base = previous or {'frames_paired': 0, 'frames_segmented': 0, 'frames_dropped': 0}
        latencies = [s['latency_ms_median'] for s in inside if s['latency_ms_median'] > 0]
        rows.append({
            'from_s': round(float(lo - start_s), 1), 'to_s': round(float(hi - start_s), 1),
            'paired': int(last['frames_paired'] - base['frames_paired']),
            'segmented': int(last['frames_segmented'] - base['frames_segmented']),
            'dropped': int(last['frames_dropped'] - base['frames_dropped']),
            'clouds_received': int(sum(lo <= t < hi for t in clouds)),
            'latency_ms_median': round(float(np.median(latencies)), 0) if latencies else None,
            'latency_ms_max': max(s['latency_ms_max'] for s in inside),
            'rss_mb': last['rss_mb'],
            'images_pending_max': int(max(s['images_pending'] for s in inside)),
        })
        previous = last
    return rows


def _soak(probe: Probe, clouds: list[float], seconds: float, window_s: float,
          progress: Progress) -> float:
    """Receive for ``seconds``, a progress line per window; return the monotonic start."""
    start = time.monotonic()
    previous: dict[str, float] | None = None
    for from_s in np.arange(0.0, seconds, window_s):
        to_s = min(from_s + window_s, seconds)
        probe.spin_until(lambda to_s=to_s: time.monotonic() - start >= to_s, window_s + 1.0)
        diagnostics: list[Received] = probe.received[DIAGNOSTICS]
        status = _status(diagnostics[-1].msg) if diagnostics else None
        inside = sum(start + from_s <= t < start + to_s for t in clouds)
        progress(window_line(float(from_s), float(to_s), status, previous, inside))
        previous = status
    return start


def run(args: argparse.Namespace, progress: Progress | None = None) -> dict:
    """Write the bag, run replay and segmenter, collect the figures."""
    progress = progress or Progress()
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    frames = [frame for _, frame in lab_frames(DEMO_FRAMES)]
    bag = out / f'lab_{args.rate:g}hz_bag'
    if not bag.exists():
        progress(f'writing the bag {bag} ({len(frames)} frames at {args.rate:g} Hz)...')
        write_rgbd_bag(bag, frames, period_s=1.0 / args.rate)
    domain = int(os.environ.get('ROS_DOMAIN_ID', 10 + os.getpid() % 90))
    clouds: list[float] = []  # arrival times only: keeping 4 MB clouds would skew memory
    with Probe({DIAGNOSTICS: DiagnosticArray}, domain) as probe:
        probe.node.create_subscription(PointCloud2, CLUSTERS,
                                       lambda _: clouds.append(time.monotonic()), probe.qos)
        progress(f'starting segmenter (method {args.method})...')
        segmenter = NodeProcess('segmenter', domain, log_dir=out / 'logs',
                                params={'method': args.method, 'diagnostics_period_s': 1.0,
                                        **IMAGE_DEPTH_OVERRIDES})
        try:
            if not segmenter.wait_for_log('warmed up', 180, probe.spin_for):
                raise RuntimeError(f'segmenter did not start:\n{segmenter.log}')
            progress(f'segmenter warmed up; starting replay in a loop, {DISCOVERY_S} s for DDS '
                     'discovery...')
            replay = NodeProcess('replay', domain, log_dir=out / 'logs',
                                 params={'bag': bag, 'loop': True, 'delay': DISCOVERY_S})
            probe.spin_for(DISCOVERY_S)
            progress(f'soaking for {args.seconds:g} s at {args.rate:g} Hz, a line per '
                     f'{args.window:g} s window')
            start = _soak(probe, clouds, args.seconds, args.window, progress)
            progress('stopping the replay; the last frame and one more status...')
            replay.stop()
            probe.spin_for(3.0)  # the last frame and one more status
        finally:
            progress('shutting down the segmenter')
            segmenter.stop()
    samples = [(r.arrived_s, _status(r.msg)) for r in probe.received[DIAGNOSTICS]]
    rows = windows(samples, clouds, start, args.window)
    final = samples[-1][1] if samples else {}
    rss = [r['rss_mb'] for r in rows]
    latencies = [r['latency_ms_median'] for r in rows if r['latency_ms_median']]
    return {
        'machine': machine(), 'method': args.method, 'rate_hz': args.rate,
        'seconds': args.seconds, 'frames_paired': int(final.get('frames_paired', 0)),
        'frames_segmented': int(final.get('frames_segmented', 0)),
        'frames_dropped': int(final.get('frames_dropped', 0)),
        'frames_malformed': int(final.get('frames_malformed', 0)),
        'clouds_received': len(clouds), 'rss_mb_first': rss[0] if rss else None,
        'rss_mb_last': rss[-1] if rss else None, 'rss_mb_max': max(rss) if rss else None,
        'latency_ms_first': latencies[0] if latencies else None,
        'latency_ms_last': latencies[-1] if latencies else None,
        'images_pending_max': max((r['images_pending_max'] for r in rows), default=0),
        'windows': rows,
    }


def markdown(report: dict) -> str:
    """Return the per-window table and the totals."""
    lines = [f'Soak: {report["method"]} at {report["rate_hz"]:g} Hz for '
             f'{report["seconds"]:g} s ({report["machine"]})', '',
             '| window (s) | paired | segmented | dropped | clouds received | latency median '
             '(ms) | latency max (ms) | RSS (MiB) | images pending (max) |',
             '|---|---:|---:|---:|---:|---:|---:|---:|---:|']
    for r in report['windows']:
        lines.append(f'| {r["from_s"]:g}-{r["to_s"]:g} | {r["paired"]} | {r["segmented"]} | '
                     f'{r["dropped"]} | {r["clouds_received"]} | {r["latency_ms_median"]} | '
                     f'{r["latency_ms_max"]:.0f} | {r["rss_mb"]:.0f} | '
                     f'{r["images_pending_max"]} |')
    lines += ['', f'Totals: {report["frames_paired"]} frames paired, '
              f'{report["frames_segmented"]} segmented, {report["frames_dropped"]} dropped '
              f'(counted), {report["frames_malformed"]} malformed; '
              f'{report["clouds_received"]} clouds received; RSS {report["rss_mb_first"]} -> '
              f'{report["rss_mb_last"]} MiB (max {report["rss_mb_max"]}).']
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m moransac_ros.soak``."""
    parser = argparse.ArgumentParser(prog='python -m moransac_ros.soak',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--method', default='mo-ransac')
    parser.add_argument('--rate', type=float, default=30.0, help='replay rate, Hz')
    parser.add_argument('--seconds', type=float, default=120.0, help='soak duration')
    parser.add_argument('--window', type=float, default=20.0, help='reporting window, s')
    parser.add_argument('--out', type=Path, default=Path('out/soak'))
    parser.add_argument('--json', type=Path, default=None)
    parser.add_argument('--quiet', action='store_true', help='no progress lines on stderr')
    args = parser.parse_args(argv)
    report = run(args, Progress(quiet=args.quiet))
    print(markdown(report))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=1))
    return 0 if report['frames_segmented'] else 1


if __name__ == '__main__':
    sys.exit(main())
