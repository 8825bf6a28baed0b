"""
``make demo``'s ROS half: the lab frames replayed through the nodes over DDS.

``make demo``'s ROS half: the lab frames as a RealSense-like bag, replayed through the
segmenter and grasp_planner over DDS; overlays, grasp poses and a summary come out, and at the
end one ``~/pick`` call on the planner's simulated arm in dry run (the plan of a pick, checked
against the workspace; nothing moves).

    python -m moransac_ros.demo --out out/demo/ros [--method NAME] [--bag DIR] [--rate 0.5]

The pick is made on the first frame with a suction target: the planner publishes a grasp pose
for exactly the clouds in which ``moransac_core.grasp``'s selection found one, so the first
frame whose cloud got a pose is replayed alone (``<out>/pick_bag``, stamped after the main bag)
to make its clusters the planner's latest, and ``~/pick`` is called then. No frame with a target:
no pick, and the summary says so.

The bag (``<out>/lab_tabletop_bag``, sqlite3, about 14 MB) is written from
``data/lab_tabletop`` when it is missing: per frame camera_info, colour ``rgb8`` and aligned
depth ``16UC1`` on the RealSense topics, one frame every ``--period`` seconds; it is replayed
at ``--rate`` so that the node keeps up on a small machine. The method is
the first of ``moransac demo``'s preference that can run here (``mo-ransac`` once its
weights ship, else ``o3d-patches``). Progress lines with the elapsed time go to stderr
(``--quiet`` silences them); the last line, on stdout, sums the run up.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import sys
from pathlib import Path

import numpy as np
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import PointCloud2
from visualization_msgs.msg import MarkerArray

from moransac_core.errors import FrameError, MethodUnavailableError
from moransac_core.geometry.clusters import summarize_clusters
from moransac_core.inference.methods import DEMO_METHOD_PREFERENCE
from moransac_core.io.bag import RgbdTopics, write_rgbd_bag
from moransac_core.io.datasets import DEMO_FRAMES
from moransac_core.io.frames import Frame
from moransac_core.visualize import overlay, save_png, side_by_side
from moransac_ros.conversions import pointcloud2_to_array, stamp_to_ns
from moransac_ros.tools.harness import NodeProcess, Probe, Progress, Received

__all__ = [
    'CLUSTERS',
    'DISCOVERY_S',
    'GRASP_POSE',
    'IMAGE_DEPTH_OVERRIDES',
    'START_NS',
    'call_pick',
    'frame_stamps',
    'lab_frames',
    'main',
    'pick_method',
    'pick_on_frame',
    'run_demo',
    'target_frames',
    'write_outputs',
]

CLUSTERS = '/moransac/clusters'
GRASP_POSE = '/moransac/grasp_pose'
START_NS = 1_700_000_000_000_000_000
DISCOVERY_S = 3.5
IMAGE_DEPTH_OVERRIDES = {
    f'qos_overrides.{topic}.subscription.depth': 5
    for topic in (RgbdTopics().color, RgbdTopics().depth)}
"""The segmenter's image subscriptions keep 5, not 1: with the node busy on a loaded machine,
Fast DDS here now and then loses a fragmented 640x480 sample into a depth-1 reliable reader
(1-2 of 9 frames in three runs; none of 9 with depth 5). The latest-frame slot still drops
stale frames, so latency does not grow."""


def lab_frames(folder: Path) -> list[tuple[str, Frame]]:
    """Return the readable frames of ``folder`` (the lab layout), by name."""
    from moransac_core.io.datasets import iter_frames

    frames = []
    for name, frame in iter_frames(folder):
        if isinstance(frame, FrameError):
            print(frame, file=sys.stderr)
            continue
        frames.append((Path(name).name.split('-')[0], frame))
    return frames


def pick_method(preference: tuple[str, ...] = DEMO_METHOD_PREFERENCE) -> str:
    """Return the first method of ``preference`` that can run in this build."""
    from moransac_core.inference.methods import make_segmenter

    for name in preference[:-1]:
        try:
            make_segmenter(name)
        except MethodUnavailableError:
            continue
        return name
    return preference[-1]


def _draw_target(image: np.ndarray, u: float, v: float, radius: int = 7) -> None:
    """Magenta ring with a white centre at pixel (u, v)."""
    rows, cols = np.ogrid[:image.shape[0], :image.shape[1]]
    distance = np.hypot(cols - u, rows - v)
    image[(distance >= radius - 2) & (distance <= radius)] = (255, 0, 200)
    image[distance <= 1.5] = 255


def frame_stamps(frames: list[tuple[str, Frame]], period_s: float,
                 ) -> dict[int, tuple[str, Frame]]:
    """Each frame by its stamp (ns) in the demo's bag, as :func:`write_rgbd_bag` writes it."""
    return {START_NS + round(i * period_s * 1e9): item for i, item in enumerate(frames)}


def target_frames(received: dict[str, list[Received]],
                  by_stamp: dict[int, tuple[str, Frame]]) -> list[str]:
    """
    Return the frames whose cloud got a grasp pose, in bag order.

    The frames whose cloud got a grasp pose (the selection found a target), in bag order.
    """
    posed = {stamp_to_ns(r.msg.header.stamp) for r in received[GRASP_POSE]}
    return [by_stamp[stamp][0] for stamp in sorted(posed & by_stamp.keys())]


def call_pick(probe: Probe, timeout_s: float = 30.0) -> dict:
    """Call ``/grasp_planner/pick`` once; its answer as ``{success, message}``."""
    from std_srvs.srv import Trigger

    client = probe.node.create_client(Trigger, '/grasp_planner/pick')
    if not probe.spin_until(client.service_is_ready, 10):
        return {'success': False, 'message': 'the service did not come up'}
    future = client.call_async(Trigger.Request())
    if not probe.spin_until(future.done, timeout_s):
        return {'success': False, 'message': f'no answer within {timeout_s} s'}
    return {'success': bool(future.result().success), 'message': future.result().message}


def pick_on_frame(probe: Probe, domain_id: int, out: Path, name: str, frame: Frame,
                  stamp_ns: int, progress: Progress, timeout_s: float = 60.0) -> dict:
    """
    Replay ``frame`` alone and call ``~/pick``.

    Replay ``frame`` alone, stamped ``stamp_ns``, so that its clusters are the planner's
    latest, then call ``~/pick``; the answer as ``{success, message, frame}``.
    """
    bag = out / 'pick_bag'
    shutil.rmtree(bag, ignore_errors=True)
    write_rgbd_bag(bag, [frame], start_ns=stamp_ns)

    def back(topic: str) -> bool:
        return any(stamp_to_ns(r.msg.header.stamp) == stamp_ns for r in probe.received[topic])

    progress(f'replaying frame {name} alone for the final pick ({DISCOVERY_S} s for DDS '
             'discovery first)...')
    replay = NodeProcess('replay', domain_id, log_dir=out / 'logs' / 'pick',
                         params={'bag': bag, 'delay': DISCOVERY_S, 'clock': True})
    try:
        probe.spin_until(lambda: back(CLUSTERS), timeout_s)
        probe.spin_until(lambda: back(GRASP_POSE), 5.0)
    finally:
        replay.stop()
    if not back(CLUSTERS):
        return {'success': False, 'frame': name,
                'message': f'frame {name} did not come back from the segmenter in {timeout_s} s'}
    progress(f'frame {name} segmented again, '
             f'{"a" if back(GRASP_POSE) else "no"} grasp pose; calling ~/pick (dry run)...')
    return {**call_pick(probe), 'frame': name}


def write_outputs(out: Path, method: str, frames: list[tuple[str, Frame]],
                  received: dict, period_s: float, segmenter_log: str,
                  pick: dict | None = None) -> dict:
    """Overlay PNGs, ``grasp_poses.json`` and ``summary.md`` / ``summary.json``."""
    by_stamp = frame_stamps(frames, period_s)
    poses = {stamp: r.msg.pose for r in received[GRASP_POSE]
             if (stamp := stamp_to_ns(r.msg.header.stamp)) in by_stamp}
    rows = []
    for record in received[CLUSTERS]:
        stamp = stamp_to_ns(record.msg.header.stamp)
        if stamp not in by_stamp:
            continue
        name, frame = by_stamp[stamp]
        points = pointcloud2_to_array(record.msg)
        valid = np.flatnonzero(np.round(frame.depth_m.reshape(-1) * 1000) > 0)
        labels = np.zeros(frame.depth_m.size, np.int32)
        labels[valid] = points['label']
        labels = labels.reshape(frame.shape)
        xyz = np.stack([points['x'], points['y'], points['z']], axis=1)
        clusters = summarize_clusters(xyz, points['label'])
        picture = overlay(frame.rgb, labels)
        pose = poses.get(stamp)
        grasp = None
        if pose is not None:
            p, q = pose.position, pose.orientation
            grasp = {'position_m': [p.x, p.y, p.z], 'orientation_xyzw': [q.x, q.y, q.z, q.w]}
            u = frame.K[0, 0] * p.x / p.z + frame.K[0, 2]
            v = frame.K[1, 1] * p.y / p.z + frame.K[1, 2]
            _draw_target(picture, u, v)
        path = save_png(out / f'{name}.png', side_by_side([frame.rgb, picture]))
        rows.append({'frame': name, 'stamp_ns': stamp, 'planes': len(clusters),
                     'coverage': round(float((points['label'] > 0).mean()), 3),
                     'median_rms_mm': round(float(np.median(clusters.rms) * 1e3), 2)
                     if len(clusters) else None,
                     'grasp': grasp, 'overlay': path.name})
    match = re.search(r'(\d+) frames paired, (\d+) segmented, (\d+) stale dropped, '
                      r'(\d+) malformed skipped', segmenter_log)
    counts = dict(zip(('paired', 'segmented', 'dropped', 'malformed'),
                      map(int, match.groups()), strict=True)) if match else {}
    summary = {'method': method, 'frames_in_bag': len(frames), 'clouds': len(rows),
               'grasp_poses': len(poses), 'segmenter': counts, 'pick_service': pick,
               'frames': rows}
    (out / 'summary.json').write_text(json.dumps(summary, indent=1))
    (out / 'grasp_poses.json').write_text(json.dumps(
        {row['frame']: row['grasp'] for row in rows}, indent=1))
    picked = pick.get('frame') if pick else None
    again = f' (frame {picked} twice: once more for the pick)' if picked else ''
    pick_line = (f'`~/pick` on the simulated arm (dry run) on frame {picked}, the first with a '
                 f'suction target: {pick["message"]}' if picked else
                 f'`~/pick`: {pick["message"]}' if pick else None)
    lines = [f'# moransac ROS demo: {method}, {len(frames)} lab frames replayed over DDS', '',
             f'{len(rows)} cluster clouds and {len(poses)} grasp poses came back; segmenter'
             f'{again}: {counts}.', '',
             *([pick_line, ''] if pick_line else []),
             '| frame | planes | coverage | median plane RMS (mm) | grasp (x, y, z) m | overlay |',
             '|---|---:|---:|---:|---|---|']
    for row in rows:
        grasp = ('(' + ', '.join(f'{c:.3f}' for c in row['grasp']['position_m']) + ')'
                 if row['grasp'] else 'none')
        lines.append(f'| {row["frame"]} | {row["planes"]} | {row["coverage"]:.2f} | '
                     f'{row["median_rms_mm"]} | {grasp} | ![{row["frame"]}]({row["overlay"]}) |')
    (out / 'summary.md').write_text('\n'.join(lines) + '\n')
    return summary


def run_demo(out: Path, frames_dir: Path, bag: Path | None, method: str | None,
             period_s: float, rate: float, domain_id: int,
             progress: Progress | None = None) -> int:
    """Write the bag if needed, run the three nodes, write the outputs; exit status."""
    progress = progress or Progress()
    out.mkdir(parents=True, exist_ok=True)
    frames = lab_frames(frames_dir)
    if not frames:
        print(f'moransac_ros demo: no frame could be read from {frames_dir}', file=sys.stderr)
        return 1
    progress(f'read {len(frames)} frames from {frames_dir}')
    bag = bag or out / 'lab_tabletop_bag'
    if not bag.exists():
        progress(f'writing the bag {bag}...')
        write_rgbd_bag(bag, [frame for _, frame in frames], period_s=period_s,
                       start_ns=START_NS)
        progress(f'wrote {bag} ({len(frames)} frames)')
    method = method or pick_method()
    by_stamp = frame_stamps(frames, period_s)
    pick_stamp = START_NS + round(len(frames) * period_s * 1e9)  # after the bag's frames
    counted = {CLUSTERS: 0, GRASP_POSE: 0}

    def announce(topic: str, record: Received) -> None:
        if topic not in counted:
            return
        stamp = stamp_to_ns(record.msg.header.stamp)
        if stamp not in by_stamp:
            return
        counted[topic] += 1
        name = by_stamp[stamp][0]
        if topic == CLUSTERS:
            progress(f'frame {name} segmented ({counted[topic]}/{len(frames)} clouds)')
        else:
            p = record.msg.pose.position
            progress(f'frame {name}: grasp pose at ({p.x:.3f}, {p.y:.3f}, {p.z:.3f}) m')

    topics = {CLUSTERS: PointCloud2, '/moransac/planes': MarkerArray, GRASP_POSE: PoseStamped}
    logs = out / 'logs'
    with Probe(topics, domain_id, on_message=announce) as probe:
        progress(f'starting segmenter (method {method}) and grasp_planner...')
        segmenter = NodeProcess('segmenter', domain_id, log_dir=logs,
                                params={'method': method, **IMAGE_DEPTH_OVERRIDES})
        # Bag time on /clock: clouds stamped in the bag count as captured with the arm at rest.
        planner = NodeProcess('grasp_planner', domain_id, log_dir=logs,
                              params={'use_sim_time': True})
        try:
            if not segmenter.wait_for_log('warmed up', 120, probe.spin_for):
                print(segmenter.log, file=sys.stderr)
                return 1
            progress(f'segmenter warmed up; replaying {len(frames)} frames, one every '
                     f'{period_s / rate:g} s, after {DISCOVERY_S} s for DDS discovery...')
            replay = NodeProcess('replay', domain_id, log_dir=logs,
                                 params={'bag': bag, 'delay': DISCOVERY_S, 'rate': rate,
                                         'clock': True})
            while replay.alive():
                probe.spin_for(0.2)
            if replay.stop() != 0:
                print(replay.log, file=sys.stderr)
                return 1
            progress('replay done; waiting for the last clouds')
            probe.spin_until(lambda: counted[CLUSTERS] >= len(frames), 30)
            probe.spin_for(1.0)  # the last grasp pose
            received = {topic: list(records) for topic, records in probe.received.items()}
            targets = target_frames(received, by_stamp)
            if targets:
                name = targets[0]
                frame = next(f for n, f in frames if n == name)
                pick = pick_on_frame(probe, domain_id, out, name, frame, pick_stamp, progress)
            else:
                pick = {'success': False, 'frame': None,
                        'message': 'no pick: no frame had a suction target'}
            progress(f'~/pick: {pick["message"]}')
        finally:
            progress('shutting down the nodes')
            segmenter.stop()
            planner.stop()
    progress('writing overlays and the summary')
    summary = write_outputs(out, method, frames, received, period_s, segmenter.log, pick)
    progress(f'wrote {len(summary["frames"])} overlays, grasp_poses.json and the summary')
    print(f'ROS demo: {summary["clouds"]} of {len(frames)} frames segmented by {method} over '
          f'DDS, {summary["grasp_poses"]} grasp poses; ~/pick (dry run) on frame '
          f'{pick["frame"]}: {pick["message"]}; see {out / "summary.md"}')
    if summary['clouds'] < len(frames):
        print(f'ROS demo: {len(frames) - summary["clouds"]} frames dropped (the node drops '
              'frames it cannot keep up with); try a lower --rate', file=sys.stderr)
    return 0 if summary['clouds'] else 1


def main(argv: list[str] | None = None) -> int:
    """``python -m moransac_ros.demo``."""
    parser = argparse.ArgumentParser(prog='python -m moransac_ros.demo',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--out', type=Path, default=Path('out/demo/ros'))
    parser.add_argument('--frames', type=Path, default=DEMO_FRAMES)
    parser.add_argument('--bag', type=Path, help='bag to replay (written when missing)')
    parser.add_argument('--method', help='segmentation method (default: the best available)')
    parser.add_argument('--period', type=float, default=2.0,
                        help='seconds between frames in a new bag (default 2)')
    parser.add_argument('--rate', type=float, default=0.5,
                        help='replay rate (default 0.5: a frame every 4 s, which a loaded '
                        '2-core machine keeps up with)')
    parser.add_argument('--quiet', action='store_true', help='no progress lines on stderr')
    args = parser.parse_args(argv)
    domain = int(os.environ.get('ROS_DOMAIN_ID', 10 + os.getpid() % 90))
    return run_demo(args.out, args.frames, args.bag, args.method, args.period, args.rate,
                    domain, Progress(quiet=args.quiet))


if __name__ == '__main__':
    sys.exit(main())
