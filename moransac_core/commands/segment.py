"""``moransac segment``: frame files into plane instances, ``OUT/<frame name>.npz`` each."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from moransac_core.commands.args import add_pipeline_options, make_method, pipeline_config
from moransac_core.errors import FrameError
from moransac_core.inference.frame import FrameResult

__all__ = ['HELP', 'NAME', 'add_arguments', 'run', 'save_result']

NAME = 'segment'
HELP = 'segment frame files into plane instances'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``moransac segment`` to ``parser``."""
    from moransac_core.inference.methods import METHODS

    parser.add_argument('frames', nargs='+', type=Path,
                        help='frame .npz files, NNNN-color.png halves of PNG pairs (with '
                        'camera_params.json beside them) or folders of either; writes '
                        'OUT/<frame name>.npz')
    parser.add_argument('--method', choices=METHODS, default='mo-ransac')
    parser.add_argument('--out', type=Path, required=True, help='output folder')
    parser.add_argument('--overlay', action='store_true', help='also write an overlay PNG')
    add_pipeline_options(parser)


def save_result(path: Path, result: FrameResult) -> None:
    """Write a segmentation as ``.npz`` with ``labels``, ``planes`` and ``seconds``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, labels=result.labels.astype(np.int32),
                        planes=result.planes.astype(np.float64),
                        seconds=np.float64(result.seconds))


def run(args: argparse.Namespace) -> int:
    """``DIR/<frame name>.npz`` per input frame; bad frames reported, exit 1 if any."""
    from moransac_core.inference.frame import segment_frame
    from moransac_core.io.datasets import iter_frame_paths
    from moransac_core.visualize import overlay, save_png

    segmenter = make_method(args, args.method)
    config = pipeline_config(args)
    failures = 0
    for name, frame in iter_frame_paths(args.frames):
        if isinstance(frame, FrameError):
            print(frame, file=sys.stderr)
            failures += 1
            continue
        result = segment_frame(frame, segmenter, config)
        out = args.out / f'{name}.npz'
        save_result(out, result)
        if args.overlay:
            save_png(out.with_suffix('.png'), overlay(frame.rgb, result.labels))
        if not args.quiet:
            print(f'{frame.name}: {result.planes.shape[0]} planes in '
                  f'{result.seconds * 1e3:.0f} ms -> {out}')
    return 1 if failures else 0
