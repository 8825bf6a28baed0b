"""``moransac eval``: score methods against ground-truth plane labels."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator
from pathlib import Path

from moransac_core.commands.args import (
    add_pipeline_options,
    floats,
    make_method,
    method_label,
    pipeline_config,
    positive_int,
    split_list,
)
from moransac_core.errors import FrameError
from moransac_core.io.frames import Frame

__all__ = ['HELP', 'NAME', 'add_arguments', 'run']

NAME = 'eval'
HELP = 'score methods against ground-truth plane labels'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``moransac eval`` to ``parser``."""
    from moransac_core.inference.methods import METHODS

    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument('--frames', type=Path, help='folder (or file) of labelled frames')
    source.add_argument('--synthetic', type=positive_int, metavar='N',
                        help='generate N synthetic frames in memory')
    parser.add_argument('--seed', type=int, default=1, help='synthetic series seed')
    parser.add_argument('--methods', type=split_list, default=None,
                        help=f'comma-separated, from {",".join(METHODS)} (default: all usable)')
    parser.add_argument('--voxel', type=floats, default=[0.005],
                        help='voxel size(s) in metres, comma-separated for a sweep')
    parser.add_argument('--json', type=Path, default=None, help='write all results as JSON')
    parser.add_argument('--include', type=Path, action='append', default=None,
                        help='add the methods of an earlier --json report of the same '
                        'frames to the tables, JSON and plot (repeatable)')
    parser.add_argument('--plot', type=Path, default=None,
                        help='write a PNG of RI/SC/VOI against voxel size')
    add_pipeline_options(parser)


def _frame_source(args: argparse.Namespace
                  ) -> tuple[Iterator[tuple[str, Frame | FrameError]], int]:
    if args.synthetic is not None:
        from moransac_core.synthetic import generate_frame

        def synthetic() -> Iterator[tuple[str, Frame | FrameError]]:
            for index in range(args.synthetic):
                yield _synthetic_name(args.seed, index), generate_frame(args.seed, index)

        return synthetic(), args.synthetic
    from moransac_core.io.datasets import iter_frames

    items = list(iter_frames(args.frames))
    return iter(items), len(items)


def _dense_frames(args: argparse.Namespace, names: list[str]) -> set[str]:
    """Return the dense-clutter frames of an in-memory synthetic series (its even indices)."""
    if args.synthetic is None:
        return set()
    dense = {_synthetic_name(args.seed, index) for index in range(0, args.synthetic, 2)}
    return dense & set(names)


def _synthetic_name(seed: int, index: int) -> str:
    return f'synthetic seed {seed} #{index}'


def run(args: argparse.Namespace) -> int:
    """
    Print markdown tables per voxel size; write JSON with per-frame numbers.

    The scene-level and plane-level tables over all frames, then, for an in-memory synthetic
    series, over its dense-clutter frames (the even indices).

    Exit 1 on frame errors.
    """
    from moransac_core.errors import ConfigError, MethodUnavailableError
    from moransac_core.evaluation.report import (
        evaluate_methods,
        include_report,
        markdown_table,
        plot_voxel_sweep,
        report_from_json,
    )
    from moransac_core.inference.methods import METHODS

    names = args.methods or list(METHODS)
    segmenters = {}
    for name in names:
        try:
            segmenters[method_label(args, name)] = make_method(args, name)
        except MethodUnavailableError as exc:
            if args.methods:
                raise
            print(f'skipping {exc}', file=sys.stderr)
    frames, total = _frame_source(args)
    report = evaluate_methods(frames, segmenters, args.voxel, pipeline_config(args), total,
                              progress=not args.quiet)
    if not report.frames:
        print('moransac eval: no frame could be scored', file=sys.stderr)
        return 1
    for path in args.include or []:
        try:
            include_report(report, report_from_json(json.loads(path.read_text())), str(path))
        except (OSError, ValueError) as error:
            raise ConfigError(f'--include {path}: {error}') from error
    tables = [markdown_table(report, voxel) for voxel in args.voxel]
    dense = _dense_frames(args, report.frames)
    if dense and len(dense) < len(report.frames):
        tables += [markdown_table(report, voxel, dense, 'dense') for voxel in args.voxel]
    print('\n\n'.join(tables))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report.to_json(), indent=1))
    if args.plot:
        plot_voxel_sweep(report, args.plot)
    return 1 if report.errors else 0
