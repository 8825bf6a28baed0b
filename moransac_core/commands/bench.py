"""``moransac bench``: stage times, merge scaling, real-frame quality (docs/BENCHMARKS.md)."""

from __future__ import annotations

import argparse
import json
import sys
from functools import partial
from pathlib import Path

from moransac_core.commands.args import (
    add_pipeline_options,
    make_method,
    method_label,
    pipeline_config,
    positive_int,
    split_list,
)
from moransac_core.errors import ConfigError, FrameError
from moransac_core.inference.segmenter import PlaneSegmenter

__all__ = ['HELP', 'NAME', 'WHAT', 'add_arguments', 'run']

NAME = 'bench'
HELP = 'benchmarks: stage times, merge scaling, real-frame quality (docs/BENCHMARKS.md)'
WHAT = ('stages', 'merge', 'lab', 'grasp', 'precision')
"""What ``moransac bench`` measures."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``moransac bench`` to ``parser``."""
    parser.add_argument('what', choices=WHAT,
                        help='stages: median ms per stage; merge: merge time at --sizes points '
                        '(each --methods entry; mo-ransac, mo-ransac-depth, fps-postprocess); '
                        'lab: label-free quality on --frames; grasp: suction target selection '
                        'time per strategy; precision: one network pass in fp32 and bf16 at '
                        '--sizes points, and what --precision chose')
    parser.add_argument('--methods', type=split_list, default=['mo-ransac'],
                        help='comma-separated method names')
    parser.add_argument('--frames', type=Path, default=None,
                        help='frame folder (default: the bundled lab frames)')
    parser.add_argument('--limit', type=positive_int, default=None,
                        help='use the first N frames')
    parser.add_argument('--repeats', type=positive_int, default=3, help='timed runs per frame')
    parser.add_argument('--sizes', type=split_list, default=None,
                        help='point counts of `bench merge` (default 8192,32768,131072) and '
                        '`bench precision` (default 4096,11000,32768: a part of a 32k cloud '
                        'is about 11000)')
    parser.add_argument('--resolutions', type=split_list, default=None,
                        help='stages only: time --limit (default 5) synthetic frames rendered '
                        'at each of these sizes instead of --frames, e.g. '
                        '640x480,848x480,1280x720 (the RealSense streams)')
    parser.add_argument('--json', type=Path, default=None, help='also write the rows as JSON')
    add_pipeline_options(parser)


def _sizes(args: argparse.Namespace, default: list[str]) -> list[int]:
    """``--sizes`` as positive ints (``default`` when not given)."""
    text = args.sizes if args.sizes is not None else default
    try:
        sizes = [int(size) for size in text]
    except ValueError as error:
        raise ConfigError(f'--sizes must be integers, got {text}') from error
    if not sizes or min(sizes) < 1:
        raise ConfigError(f'--sizes must be positive integers, got {text}')
    return sizes


def _check_methods(args: argparse.Namespace) -> None:
    from moransac_core.inference.methods import LEARNED_METHODS

    if not args.methods:
        raise ConfigError('--methods is empty')
    unmerged = [name for name in args.methods if name not in LEARNED_METHODS]
    if args.what == 'merge' and unmerged:  # only MO-RANSAC and its ablation have a merge
        raise ConfigError(f'{", ".join(unmerged)}: no merge stage to time; bench merge '
                          f'--methods takes {", ".join(LEARNED_METHODS)}')
    networked = [name for name in LEARNED_METHODS if name != 'fps-postprocess']
    unnetworked = [name for name in args.methods if name not in networked]
    if args.what == 'precision' and unnetworked:
        raise ConfigError(f'{", ".join(unnetworked)}: no network to time; bench precision '
                          f'--methods takes {", ".join(networked)}')


def run(args: argparse.Namespace) -> int:
    """Print a markdown table of ``args.what``, optionally JSON; exit 1 on frame errors."""
    from moransac_core.evaluation import benchmarks
    from moransac_core.io.datasets import DEMO_FRAMES, iter_frames

    _check_methods(args)
    frames, failures = [], 0
    for _, frame in iter_frames(args.frames or DEMO_FRAMES):
        if isinstance(frame, FrameError):
            print(frame, file=sys.stderr)
            failures += 1
        else:
            frames.append(frame)
        if args.limit and len(frames) == args.limit:
            break
    if not frames:
        print('moransac bench: no frame could be read', file=sys.stderr)
        return 1
    config = pipeline_config(args)

    def make(name: str) -> PlaneSegmenter:
        return make_method(args, name)

    if args.what == 'stages' and args.resolutions:
        rows = []
        for resolution in args.resolutions:
            shots = benchmarks.resolution_frames(resolution, args.limit or 5)
            rows += [{'method': method_label(args, name), 'resolution': resolution,
                      **benchmarks.stage_times(shots, make(name), config, args.repeats)}
                     for name in args.methods]
    elif args.what == 'stages':
        rows = [{'method': method_label(args, name),
                 **benchmarks.stage_times(frames, make(name), config, args.repeats)}
                for name in args.methods]
    elif args.what == 'precision':
        sizes = _sizes(args, ['4096', '11000', '32768'])
        rows = [{'method': method_label(args, name), **row} for name in args.methods
                for row in benchmarks.precision_times(make(name), sizes, args.repeats)]
    elif args.what == 'merge':
        sizes = _sizes(args, ['8192', '32768', '131072'])
        rows = [{'method': method_label(args, name), **row} for name in args.methods
                for row in benchmarks.merge_scaling(frames[0], sizes,
                                                    partial(make, name), args.repeats)]
    elif args.what == 'grasp':
        rows = benchmarks.grasp_times(
            frames, {method_label(args, name): make(name) for name in args.methods}, config,
            args.repeats)
    else:
        rows = benchmarks.proxy_table(
            frames, {method_label(args, name): make(name) for name in args.methods}, config)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({'what': args.what, 'frames': len(frames),
                                         'num_points': config.num_points, 'rows': rows},
                                        indent=1))
    print(benchmarks.markdown(rows))
    return 1 if failures else 0
