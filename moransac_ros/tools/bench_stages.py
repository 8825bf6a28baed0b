r"""
The segmenter node's work per frame, stage by stage, in one process (no DDS).

    python -m moransac_ros.bench_stages --methods mo-ransac,o3d-patches \
        --resolutions 640x480,848x480,1280x720 --json out/bench_node_stages.json

What the node's worker does with a colour/depth pair, each step timed: ``to_frame`` (the
``Image`` and ``CameraInfo`` messages to a validated frame: decoding, depth to metres, the
intrinsics), the pipeline's own stages (``moransac bench stages``: ``cloud``, the
segmenter's stages, ``labels``), ``to_cloud`` (the labelled ``PointCloud2``) and ``markers``
(the planes' ``MarkerArray``, with the cluster summary it draws). ``node`` is their sum,
the node's time per frame without the middleware. The 640x480 rows use the bundled lab
frames, the others synthetic frames rendered at that size (``--limit`` of them, default 5;
:func:`moransac_core.evaluation.benchmarks.resolution_frames`). Medians in milliseconds; one
untimed
frame first per method and resolution.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header

from moransac_core.evaluation.benchmarks import markdown, resolution_frames
from moransac_core.geometry.clusters import summarize_clusters
from moransac_core.inference.frame import PipelineConfig, segment_frame
from moransac_core.inference.methods import make_segmenter
from moransac_core.inference.segmenter import PlaneSegmenter
from moransac_core.io.datasets import DEMO_FRAMES, iter_frames
from moransac_core.io.frames import Frame
from moransac_ros.conversions import labelled_cloud, numpy_to_image, rgbd_frame
from moransac_ros.markers import plane_markers

__all__ = ['main', 'node_stage_times']


def _messages(frame: Frame) -> tuple:
    """Return the frame as the RealSense driver sends it: rgb8, 16UC1 millimetres, camera_info."""
    header = Header(frame_id='camera_color_optical_frame')
    color = numpy_to_image(frame.rgb, 'rgb8', header=header)
    depth = numpy_to_image(np.round(np.nan_to_num(frame.depth_m) * 1000).astype(np.uint16),
                           '16UC1', header=header)
    info = CameraInfo(header=header, height=frame.shape[0], width=frame.shape[1],
                      k=frame.K.reshape(-1).tolist(), distortion_model='plumb_bob')
    return color, depth, info


def node_stage_times(frames: Sequence[Frame], segmenter: PlaneSegmenter,
                     pipeline: PipelineConfig, repeats: int = 2) -> dict[str, float]:
    """Median milliseconds of each step of the node's worker on ``frames`` (module doc)."""
    messages = [_messages(frame) for frame in frames]
    rows: dict[str, list[float]] = {}

    def one(color: Image, depth: Image, info: CameraInfo) -> dict[str, float]:
        start = time.perf_counter()
        frame = rgbd_frame(color, depth, info, 'bench')
        stages = {'to_frame': time.perf_counter() - start}
        result = segment_frame(frame, segmenter, pipeline)
        inner = dict(getattr(segmenter, 'last_stage_seconds', {}) or {})
        stages['cloud'] = result.stage_seconds['cloud']
        stages.update(inner or {'segment': result.stage_seconds['segment']})
        stages['labels'] = result.stage_seconds['labels']
        start = time.perf_counter()
        valid, xyz, labels = result.labelled_points(frame)
        labelled_cloud(xyz, frame.rgb.reshape(-1, 3)[valid], labels, color.header)
        stages['to_cloud'] = time.perf_counter() - start
        start = time.perf_counter()
        plane_markers(summarize_clusters(xyz, labels), color.header)
        stages['markers'] = time.perf_counter() - start
        stages['node'] = (stages['to_frame'] + result.seconds + stages['to_cloud']
                          + stages['markers'])
        return stages

    one(*messages[0])  # warm-up
    for message in messages:
        for _ in range(repeats):
            for key, value in one(*message).items():
                rows.setdefault(key, []).append(value)
    return {key: float(np.median(values) * 1e3) for key, values in rows.items()}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m moransac_ros.bench_stages',
                                     description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--methods', default='mo-ransac',
                        help='comma-separated method names (default mo-ransac)')
    parser.add_argument('--resolutions', default='640x480,848x480,1280x720',
                        help='WxH sizes; 640x480 is the lab frames, the others synthetic')
    parser.add_argument('--limit', type=int, default=5,
                        help='synthetic frames per resolution (default 5)')
    parser.add_argument('--repeats', type=int, default=2, help='timed runs per frame')
    parser.add_argument('--json', type=Path, default=None, help='also write the rows as JSON')
    args = parser.parse_args(argv)
    methods = [name for name in args.methods.split(',') if name]
    pipeline = PipelineConfig()
    rows = []
    for resolution in [r for r in args.resolutions.split(',') if r]:
        if resolution == '640x480':
            frames = [f for _, f in iter_frames(DEMO_FRAMES) if isinstance(f, Frame)]
        else:
            frames = resolution_frames(resolution, args.limit)
        for name in methods:
            print(f'{resolution} {name}: {len(frames)} frames', file=sys.stderr)
            rows.append({'method': name, 'resolution': resolution,
                         **node_stage_times(frames, make_segmenter(name), pipeline,
                                            args.repeats)})
    table = markdown(rows)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({'rows': rows}, indent=1))
    print(table)
    return 0


if __name__ == '__main__':
    sys.exit(main())
