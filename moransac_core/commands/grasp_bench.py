"""``moransac grasp-bench``: its options and the work behind it."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from moransac_core.commands.args import non_negative_int, positive_int, split_list
from moransac_core.errors import ConfigError
from moransac_core.grasp_bench.normal_std import METHOD as NORMAL_STD_METHOD

if TYPE_CHECKING:
    from moransac_core.grasp_bench.protocol import BenchRow

__all__ = ['DEFAULT_METHODS', 'EXTRA_METHODS', 'GROUND_TRUTH', 'HELP', 'MIX_CHOICES', 'NAME',
           'NORMAL_STD', 'add_arguments', 'build_rows', 'mixes_to_run', 'run']

NAME = 'grasp-bench'
HELP = 'simulated suction grasp benchmark (Tables II and III of the paper)'

NORMAL_STD = NORMAL_STD_METHOD
"""SuctionNet-1Billion's training-free baseline (``normal_std.py``); it has no strategy."""

GROUND_TRUTH = 'ground-truth'
"""Perfect segments from the renderer's labels: the upper bound of each strategy."""

DEFAULT_METHODS = ('mo-ransac', 'ransac', 'gc-ransac', 'magsac', 'magsac++', 'ops',
                   'o3d-patches', NORMAL_STD)
EXTRA_METHODS = (GROUND_TRUTH,)
"""Accepted by ``--methods`` but not run by default."""


MIX_CHOICES = ('standard', 'hard', 'both')
"""``--mix``: a scene mix of ``scenes.MIXES``, or both (hard first, then standard)."""


def mixes_to_run(mix: str) -> tuple[str, ...]:
    """Return the scene mixes that ``--mix mix`` plays, in the order their tables are printed."""
    if mix not in MIX_CHOICES:
        raise ConfigError(f'unknown mix {mix!r}; choose from {", ".join(MIX_CHOICES)}')
    return ('hard', 'standard') if mix == 'both' else (mix,)


def _suffixed(path: Path, mix: str) -> Path:
    """``results.json`` -> ``results-hard.json`` (with ``--mix both``: one file per mix)."""
    return path.with_name(f'{path.stem}-{mix}{path.suffix}')



def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``moransac grasp-bench`` to ``parser``."""
    from moransac_core.grasp import STRATEGIES
    from moransac_core.grasp_bench.cup import CupConfig
    from moransac_core.inference.frame import PipelineConfig

    parser.add_argument('--rounds', type=positive_int, default=10, help='rounds per method')
    parser.add_argument('--boxes', type=non_negative_int, default=5,
                        help='boxes (planar objects) per round')
    parser.add_argument('--cylinders', type=non_negative_int, default=2,
                        help='cans (curved objects) per round')
    parser.add_argument('--mix', choices=MIX_CHOICES, default='standard',
                        help='scene mix: standard (the usual rounds), hard (every round has a '
                        'row of touching boxes, an identical pair, two cans with close caps '
                        'and a flat box) or both (two tables, hard first; --json and --plot '
                        'get -hard and -standard suffixes)')
    parser.add_argument('--methods', type=split_list, default=list(DEFAULT_METHODS),
                        help='comma-separated, from segmentation methods, '
                        f'{NORMAL_STD} and {GROUND_TRUTH} (default: '
                        f'{",".join(DEFAULT_METHODS)})')
    parser.add_argument('--strategies', type=split_list, default=list(STRATEGIES),
                        help='target selection strategies of the segmentation methods '
                        f'(default: {",".join(STRATEGIES)})')
    parser.add_argument('--seed', type=non_negative_int, default=0,
                        help='series seed of the round scenes and render noise')
    parser.add_argument('--cup-radius-m', type=float, default=CupConfig().radius_m,
                        help='suction cup rim radius, for the judge and every picker')
    parser.add_argument('--num-points', type=positive_int,
                        default=PipelineConfig().num_points,
                        help='points sampled per frame for the segmentation methods')
    parser.add_argument('--json', type=Path, default=None, help='write every attempt as JSON')
    parser.add_argument('--plot', type=Path, default=None,
                        help='write a PNG bar chart of success and clearance')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')


def _check_names(methods: list[str], strategies: list[str]) -> None:
    from moransac_core.grasp import STRATEGIES
    from moransac_core.inference.methods import METHODS

    known = (*METHODS, NORMAL_STD, *EXTRA_METHODS)
    if not methods:
        raise ConfigError('--methods is empty')
    for name in methods:
        if name not in known:
            raise ConfigError(f'unknown method {name!r}; choose from {", ".join(known)}')
    for name in strategies:
        if name not in STRATEGIES:
            raise ConfigError(f'unknown strategy {name!r}; choose from {", ".join(STRATEGIES)}')
    if not strategies and any(m != NORMAL_STD for m in methods):
        raise ConfigError('--strategies is empty')


def build_rows(methods: list[str], strategies: list[str], cup_radius_m: float,
               num_points: int, seed: int = 0) -> list[BenchRow]:
    """
    One ``BenchRow`` per method and strategy (one for the normal-STD baseline), in order.

    Raises ConfigError for an unknown method or strategy, MethodUnavailableError for a
    method that cannot run in this build.
    """
    from moransac_core.grasp_bench.pickers import (
        LabelPicker,
        NormalStdPicker,
        ground_truth_source,
        segmentation_labels,
        strategy_rule,
    )
    from moransac_core.grasp_bench.protocol import BenchRow
    from moransac_core.inference.frame import PipelineConfig
    from moransac_core.inference.methods import make_segmenter

    methods = list(dict.fromkeys(methods))
    strategies = list(dict.fromkeys(strategies))
    _check_names(methods, strategies)
    pipeline = PipelineConfig(num_points=num_points, seed=seed)
    rows: list[BenchRow] = []
    for method in methods:
        if method == NORMAL_STD:
            rows.append(BenchRow(method, '', NormalStdPicker()))
            continue
        if method == GROUND_TRUTH:
            source = ground_truth_source()
        else:
            source = segmentation_labels(make_segmenter(method, seed=seed), pipeline)
        for strategy in strategies:
            rows.append(BenchRow(method, strategy,
                                 LabelPicker(source, strategy_rule(strategy, cup_radius_m))))
    return rows


def run(args: argparse.Namespace) -> int:
    """
    ``moransac grasp-bench``: play the rounds, print the tables, write JSON and plot.

    With ``--mix both`` the hard rounds are played and printed first, then the standard ones,
    each under its own heading; the JSON and the plot get one file per mix.
    """
    from moransac_core.grasp_bench.cup import CupConfig
    from moransac_core.grasp_bench.protocol import ProtocolConfig, run_benchmark
    from moransac_core.grasp_bench.report import markdown, plot_rates, write_json
    from moransac_core.grasp_bench.scenes import BenchSceneConfig

    mixes = mixes_to_run(args.mix)
    configs = [ProtocolConfig(rounds=args.rounds, seed=args.seed,
                              scene=BenchSceneConfig(n_boxes=args.boxes,
                                                     n_cylinders=args.cylinders, mix=mix),
                              cup=CupConfig(radius_m=args.cup_radius_m))
               for mix in mixes]  # all validated before any round is played
    # fresh pickers per mix, so the standard table of --mix both equals --mix standard's
    row_sets = [build_rows(args.methods, args.strategies, args.cup_radius_m, args.num_points)
                for _ in mixes]
    for mix, config, rows in zip(mixes, configs, row_sets, strict=True):
        report = run_benchmark(rows, config, progress=not args.quiet)
        if len(mixes) > 1:
            print(f'## {mix.capitalize()} scene mix\n')
        print(markdown(report))
        if len(mixes) > 1 and mix != mixes[-1]:
            print()
        label = f'{mix} mix: ' if len(mixes) > 1 else ''
        print(f'\n{label}{len(rows)} rows x {config.rounds} rounds in {report.seconds:.0f} s '
              f'(rendering {report.render_seconds:.0f} s)', file=sys.stderr)
        if args.json:
            write_json(report, _suffixed(args.json, mix) if len(mixes) > 1 else args.json)
        if args.plot:
            plot_rates(report, _suffixed(args.plot, mix) if len(mixes) > 1 else args.plot)
    return 0
