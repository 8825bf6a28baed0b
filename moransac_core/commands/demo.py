"""``moransac demo``: segment the bundled real lab frames, write overlays and a summary."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from moransac_core.commands.args import add_pipeline_options, first_available, pipeline_config
from moransac_core.errors import FrameError
from moransac_core.io.frames import Frame

__all__ = ['HELP', 'NAME', 'PICK_COLOURS', 'add_arguments', 'run', 'write_demo_summary']

NAME = 'demo'
HELP = 'segment the bundled real lab frames, write overlays'

PICK_COLOURS = {'highest_centroid': (255, 0, 255), 'seal_aware': (0, 255, 0)}
"""Colours of the demo's picks on the overlays, by strategy."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``moransac demo`` to ``parser``."""
    from moransac_core.inference.methods import METHODS

    parser.add_argument('--frames', type=Path, default=None,
                        help='frame folder (default: lab)')
    parser.add_argument('--method', choices=METHODS, default=None,
                        help='default: the best method available')
    parser.add_argument('--out', type=Path, default=Path('out/demo'))
    add_pipeline_options(parser)


def run(args: argparse.Namespace) -> int:
    """Overlays and ``summary.md`` of the lab frames in ``args.out``; exit 1 on frame errors."""
    from moransac_core.evaluation.quality import cluster_quality
    from moransac_core.inference.frame import segment_frame
    from moransac_core.inference.methods import DEMO_METHOD_PREFERENCE
    from moransac_core.io.datasets import DEMO_FRAMES, iter_frames
    from moransac_core.visualize import overlay, save_png, side_by_side

    frames_dir = args.frames or DEMO_FRAMES
    preference = (args.method,) if args.method else DEMO_METHOD_PREFERENCE
    method, segmenter = first_available(preference, args)
    config = pipeline_config(args)
    rows, failures = [], 0
    for name, frame in iter_frames(frames_dir):
        if isinstance(frame, FrameError):
            print(frame, file=sys.stderr)
            failures += 1
            continue
        result = segment_frame(frame, segmenter, config)
        stem = Path(name).name.split('.')[0]
        labelled = overlay(frame.rgb, result.labels)
        picks = _demo_picks(frame, result.labels, labelled)
        picture = save_png(args.out / f'{stem}.png', side_by_side([frame.rgb, labelled]))
        quality = cluster_quality(frame, result)
        rows.append({'frame': stem, 'planes': int(result.planes.shape[0]),
                     'ms': round(result.seconds * 1e3, 1), **quality, 'picks': picks,
                     'overlay': picture.name})
        if not args.quiet:
            where = {s: p['point'] if p['ok'] else p['reason'] for s, p in picks.items()}
            print(f'{stem}: {rows[-1]["planes"]} planes, {rows[-1]["ms"]:.0f} ms, '
                  f'coverage {quality["coverage"]:.2f}, picks {where} -> {picture}')
    if not rows:
        print(f'moransac demo: no frame could be read from {frames_dir}', file=sys.stderr)
        return 1
    write_demo_summary(args.out, method, frames_dir, rows)
    print(f'demo: {len(rows)} frames segmented with {method}; see {args.out / "summary.md"}')
    return 1 if failures else 0


def _demo_picks(frame: Frame, labels: np.ndarray, picture: np.ndarray
                ) -> dict[str, dict[str, Any]]:
    """Return the pick of each strategy, drawn on ``picture`` (a cup rim and a cross)."""
    from moransac_core.grasp import STRATEGIES, GraspConfig, select_grasp_in_frame
    from moransac_core.visualize import draw_pick

    picks: dict[str, dict[str, Any]] = {}
    for strategy in STRATEGIES:
        config = GraspConfig(strategy=strategy)
        best = select_grasp_in_frame(frame, labels, config).best
        if best is None:
            picks[strategy] = {'ok': False, 'reason': 'no target'}
            continue
        draw_pick(picture, frame.K, best.point, best.normal, config.cup_radius_m,
                  PICK_COLOURS[strategy])
        picks[strategy] = {'ok': True, 'point': [round(float(v), 4) for v in best.point],
                           'cluster': best.cluster, 'height_m': round(best.height_m, 4)}
    return picks


def write_demo_summary(out: Path, method: str, frames_dir: Path,
                       rows: list[dict[str, Any]]) -> None:
    """Write ``summary.json`` and a ``summary.md`` table of the demo frames."""
    out.mkdir(parents=True, exist_ok=True)
    (out / 'summary.json').write_text(json.dumps(
        {'method': method, 'frames_dir': str(frames_dir), 'frames': rows}, indent=1))
    lines = [f'# moransac demo: {method} on {frames_dir}', '',
             'Suction picks drawn on the overlays (cup rim and centre, camera frame in metres): '
             "magenta highest_centroid (the paper's rule), green seal_aware.", '',
             '| frame | planes | ms | coverage | median plane RMS (mm) | highest_centroid | '
             'seal_aware | overlay |',
             '|---|---:|---:|---:|---:|---|---|---|']

    def pick(row: dict[str, Any], strategy: str) -> str:
        choice = row.get('picks', {}).get(strategy, {'ok': False})
        return (f'cluster {choice["cluster"]} at {choice["point"]}' if choice['ok']
                else 'none')

    for row in rows:
        lines.append(f'| {row["frame"]} | {row["planes"]} | {row["ms"]:.0f} | '
                     f'{row["coverage"]:.2f} | {row["median_rms_mm"]:.1f} | '
                     f'{pick(row, "highest_centroid")} | {pick(row, "seal_aware")} | '
                     f'![{row["frame"]}]({row["overlay"]}) |')
    (out / 'summary.md').write_text('\n'.join(lines) + '\n')
