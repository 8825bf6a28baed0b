"""``moransac grasp``: a suction target for a frame, or a JSON-lines service of them."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from moransac_core.commands.args import add_pipeline_options, pipeline_config
from moransac_core.errors import ConfigError, FrameError

__all__ = ['HELP', 'NAME', 'add_arguments', 'run']

NAME = 'grasp'
HELP = 'a suction target for a frame, or a JSON-lines service of them (--serve)'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``moransac grasp`` to ``parser``."""
    from moransac_core.grasp import STRATEGIES, GraspConfig
    from moransac_core.grasp_bench.normal_std import METHOD as NORMAL_STD
    from moransac_core.inference.methods import METHODS

    parser.add_argument('frame', nargs='?', type=Path, default=None,
                        help='frame .npz file, NNNN-color.png of a PNG pair, or a folder of '
                        'frames (one JSON line each)')
    parser.add_argument('--serve', action='store_true',
                        help='answer JSON lines {"frame": PATH} from stdin on stdout')
    parser.add_argument('--method', choices=(*METHODS, NORMAL_STD), default='mo-ransac',
                        help=f"a plane method, or {NORMAL_STD} (SuctionNet-1Billion's "
                        'training-free baseline: no segments, so no --strategy other than '
                        'the default; cluster and height_m are null)')
    parser.add_argument('--strategy', choices=STRATEGIES, default=GraspConfig().strategy)
    parser.add_argument('--cup-radius-m', type=float, default=GraspConfig().cup_radius_m,
                        help='suction cup rim radius')
    add_pipeline_options(parser)


def run(args: argparse.Namespace) -> int:
    """
    One JSON answer for FRAME, or a JSON-lines service (``--serve``).

    FRAME is an ``.npz``, one half of a PNG pair or a folder (see ``iter_frame_paths``); a
    folder of several frames gives one answer a line, each with its ``frame`` name.
    """
    import logging
    import os

    from moransac_core.grasp import GraspConfig
    from moransac_core.grasp.service import GraspService, serve

    if (args.frame is None) == (not args.serve):
        raise ConfigError('give either a FRAME file or --serve')
    config = GraspConfig(strategy=args.strategy, cup_radius_m=args.cup_radius_m)
    if not args.serve:
        from moransac_core.io.datasets import iter_frame_paths

        service = GraspService(args.method, config, pipeline_config(args),
                               seed=args.sample_seed, weights_path=args.weights,
                               precision=args.precision)
        single = not args.frame.is_dir()
        failures = 0
        for name, frame in iter_frame_paths([args.frame]):
            reply = ({'ok': False, 'reason': str(frame)} if isinstance(frame, FrameError)
                     else service.grasp_frame(frame))
            print(json.dumps(reply if single else {'frame': name, **reply}))
            failures += not reply['ok']
        return 1 if failures else 0
    # Answers own the real stdout; anything else written there (a library's print, a native
    # warning) goes to stderr instead, so the protocol stays one JSON object a line.
    answers = os.fdopen(os.dup(sys.stdout.fileno()), 'w', buffering=1)
    sys.stdout.flush()
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO,
                        stream=sys.stderr, format='moransac grasp: %(message)s')
    service = GraspService(args.method, config, pipeline_config(args), seed=args.sample_seed,
                           weights_path=args.weights, precision=args.precision)
    logging.getLogger(__name__).info('serving %s (%s); one JSON line per request',
                                     args.method, service.config.strategy
                                     if service.segmenter is not None else 'no strategy')
    answered = serve(service, sys.stdin, answers.write)
    answers.close()
    print(f'moransac grasp: answered {answered} requests', file=sys.stderr)
    return 0
