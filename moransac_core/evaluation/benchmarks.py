"""
Benchmarks behind ``moransac bench``: stage times, merge scaling, label-free quality.

Each returns plain rows (dicts) that :func:`markdown` turns into a table for
docs/BENCHMARKS.md; the command also writes them as JSON. Times are wall-clock medians in
milliseconds, after one warm-up run (imports, first-call allocations).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any, cast

import numpy as np

from moransac_core.evaluation.quality import cluster_quality
from moransac_core.inference.frame import PipelineConfig, prepare_cloud, segment_frame
from moransac_core.inference.segmenter import PlaneSegmenter
from moransac_core.io.frames import Frame

__all__ = [
    'PIPELINE_STAGES',
    'REALSENSE_RESOLUTIONS',
    'grasp_times',
    'markdown',
    'merge_scaling',
    'precision_times',
    'proxy_table',
    'resolution_frames',
    'stage_times',
]

PIPELINE_STAGES = ('cloud', 'segment', 'labels')
"""Stages of :func:`~moransac_core.inference.frame.segment_frame`: sampling with normals, the
segmenter, labels mapped back to every valid pixel."""


def _median_ms(values: Sequence[float]) -> float:
    return float(np.median(values) * 1e3) if len(values) else float('nan')


def stage_times(frames: Sequence[Frame], segmenter: PlaneSegmenter,
                pipeline: PipelineConfig, repeats: int = 3) -> dict[str, float]:
    """
    Median milliseconds per stage of ``segmenter`` on ``frames``, each run ``repeats`` times.

    Keys: ``cloud`` (sampling and normals), the segmenter's own stages when it reports them
    (``last_stage_seconds``, e.g. split, network, ransac, merge, finish), ``labels`` (back to
    every valid pixel) and ``total``. One untimed warm-up run on the first frame comes first.
    """
    segment_frame(frames[0], segmenter, pipeline)
    rows: dict[str, list[float]] = {}
    for frame in frames:
        for _ in range(repeats):
            result = segment_frame(frame, segmenter, pipeline)
            inner = dict(getattr(segmenter, 'last_stage_seconds', {}) or {})
            stages = {'cloud': result.stage_seconds['cloud'], **inner}
            if not inner:
                stages['segment'] = result.stage_seconds['segment']
            stages['labels'] = result.stage_seconds['labels']
            stages['total'] = result.seconds
            for key, value in stages.items():
                rows.setdefault(key, []).append(value)
    return {key: _median_ms(values) for key, values in rows.items()}


REALSENSE_RESOLUTIONS = {'640x480': 615.0, '848x480': 615.0, '1280x720': 922.5}
"""The RealSense D400 colour streams the node meets (``rs_launch`` defaults 640x480 and
848x480, and 1280x720), each with its focal length in pixels (the same field of view across
the 16:9 modes, a D435's)."""


def resolution_frames(resolution: str, count: int, seed: int = 13) -> list[Frame]:
    """
    Return ``count`` synthetic frames (series ``seed``) rendered at ``resolution`` (``WxH``).

    The principal point centred, focal length by :data:`REALSENSE_RESOLUTIONS` (or scaled from
    640x480's for another size): the same scenes at every resolution.
    """
    from moransac_core.synthetic import SyntheticConfig
    from moransac_core.synthetic.generate import generate_frame

    try:
        width, height = (int(part) for part in resolution.lower().split('x'))
    except ValueError:
        raise ValueError(f'resolution must be WxH, e.g. 848x480, got {resolution!r}') from None
    focal = REALSENSE_RESOLUTIONS.get(f'{width}x{height}', 615.0 * height / 480)
    config = SyntheticConfig(image_width_px=width, image_height_px=height, fx_px=focal,
                             fy_px=focal, cx_px=width / 2, cy_px=height / 2)
    return [generate_frame(seed, index, config) for index in range(count)]


def precision_times(segmenter: PlaneSegmenter, sizes: Sequence[int],
                    repeats: int = 3) -> list[dict[str, object]]:
    """
    One DPC forward pass by path at each of ``sizes`` points, median ms.

    Torch fp32 and bf16 and ONNX Runtime fp32 (``onnxruntime_ms``; None without it), the
    three alternating. A size below the network's ``min_points`` is raised to it (the row's
    ``points``). ``segmenter`` is a learned method
    (:class:`~moransac_core.inference.MORansacSegmenter`); each row also says what its
    precision setting chose, why, and which runtime runs it (``auto`` never measures: these
    times are for choosing ``precision: bf16`` by hand).
    """
    if not hasattr(segmenter, 'forward_seconds'):
        from moransac_core.errors import ConfigError

        raise ConfigError(f'{segmenter.name}: no network to time in fp32 and bf16')
    choice = cast(Any, segmenter).precision
    runtime = cast(Any, segmenter).runtime
    rows: list[dict[str, object]] = []
    for size in sizes:
        fed, times = segmenter.forward_seconds(size, repeats)
        fp32_s, bf16_s, onnx_s = times['fp32'], times['bf16'], times['onnxruntime']
        fp32_best = fp32_s if onnx_s is None else min(fp32_s, onnx_s)
        rows.append({'points': fed, 'fp32_ms': round(fp32_s * 1e3, 1),
                     'bf16_ms': round(bf16_s * 1e3, 1),
                     'onnxruntime_ms': None if onnx_s is None else round(onnx_s * 1e3, 1),
                     'bf16_over_fp32': round(bf16_s / fp32_s, 2),
                     'bf16_over_best_fp32': round(bf16_s / fp32_best, 2),
                     'runs_in': choice.precision, 'runtime': runtime,
                     'requested': choice.requested, 'why': choice.reason})
    return rows


def merge_scaling(frame: Frame, sizes: Sequence[int], make: Callable[[], PlaneSegmenter],
                  repeats: int = 3) -> list[dict[str, float]]:
    """
    Return the merge stage's median time on ``frame`` sampled to each of ``sizes`` points.

    ``make`` builds the MO-RANSAC segmenter (any variant: its ``last_stage_seconds`` has a
    ``merge`` entry). Rows: ``points``, ``merge_ms``, ``total_segment_ms`` and
    ``ms_per_kpoint`` (merge time per 1000 points: flat when the cost grows linearly).
    """
    segmenter = make()
    rows = []
    for size in sizes:
        cloud = prepare_cloud(frame, PipelineConfig(num_points=int(size))).cloud
        segmenter.segment(cloud)  # warm-up at this size
        merge, total = [], []
        for _ in range(repeats):
            start = time.perf_counter()
            segmenter.segment(cloud)
            total.append(time.perf_counter() - start)
            merge.append(cast(Any, segmenter).last_stage_seconds['merge'])
        rows.append({'points': len(cloud), 'merge_ms': _median_ms(merge),
                     'total_segment_ms': _median_ms(total),
                     'ms_per_kpoint': _median_ms(merge) / (len(cloud) / 1000)})
    return rows


def proxy_table(frames: Sequence[Frame], segmenters: dict[str, PlaneSegmenter],
                pipeline: PipelineConfig) -> list[dict[str, float | str]]:
    """
    Label-free quality of each method on real frames (no ground truth), averaged over frames.

    Rows per method: ``within_10mm`` (share of labelled pixels within 10 mm of their
    cluster's plane), ``within_noise`` (within 10 mm or 3 σ(z), whichever is wider),
    ``coverage`` (share of valid pixels labelled), ``planes`` per frame,
    ``median_rms_mm`` and ``ms`` per frame.
    """
    rows: list[dict[str, float | str]] = []
    for name, segmenter in segmenters.items():
        scores, planes, seconds = [], [], []
        for frame in frames:
            result = segment_frame(frame, segmenter, pipeline)
            scores.append(cluster_quality(frame, result))
            planes.append(result.planes.shape[0])
            seconds.append(result.seconds)
        rows.append({'method': name, **{key: float(np.nanmean([s[key] for s in scores]))
                                        for key in scores[0]},
                     'planes': float(np.mean(planes)), 'ms': _median_ms(seconds)})
    return rows


def grasp_times(frames: Sequence[Frame], segmenters: dict[str, PlaneSegmenter],
                pipeline: PipelineConfig, repeats: int = 3) -> list[dict[str, float | str]]:
    """
    Time suction target selection on each method's labels.

    Suction target selection on each method's labels: median ms per frame for each strategy
    (segmentation not counted) and the share of frames with a target.
    """
    from moransac_core.grasp import STRATEGIES, GraspConfig, select_grasp_in_frame

    rows: list[dict[str, float | str]] = []
    for name, segmenter in segmenters.items():
        labelled = [(frame, segment_frame(frame, segmenter, pipeline).labels)
                    for frame in frames]
        for strategy in STRATEGIES:
            config = GraspConfig(strategy=strategy)
            seconds, found = [], 0
            for frame, labels in labelled:
                times = []
                for _ in range(repeats):
                    start = time.perf_counter()
                    best = select_grasp_in_frame(frame, labels, config).best
                    times.append(time.perf_counter() - start)
                seconds.append(min(times))
                found += best is not None
            rows.append({'method': name, 'strategy': strategy,
                         'ms': _median_ms(seconds), 'ms_max': max(seconds) * 1e3,
                         'with_target': found / len(labelled)})
    return rows


def _cell(value: object) -> str:
    if not isinstance(value, float):
        return str(value)
    return f'{value:.0f}' if abs(value) >= 100 else f'{value:.1f}' if abs(value) >= 10 else (
        f'{value:.3f}')


def markdown(rows: Sequence[dict[str, Any]]) -> str:
    """
    Build a markdown table of ``rows``.

    Every key of any row, in order of appearance (``total`` and ``node`` last); '-' where a
    row has none (a baseline has no network stage).
    """
    if not rows:
        return ''
    keys = list(dict.fromkeys(key for row in rows for key in row))
    for total in ('total', 'node'):  # the totals last, after every stage
        if total in keys:
            keys.append(keys.pop(keys.index(total)))
    lines = ['| ' + ' | '.join(keys) + ' |', '|' + '---|' * len(keys)]
    for row in rows:
        cells = [_cell(row[k]) if k in row else '-' for k in keys]
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)
