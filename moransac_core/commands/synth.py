"""``moransac synth``: write synthetic tabletop frames with exact ground truth."""

from __future__ import annotations

import argparse
from pathlib import Path

from moransac_core.commands.args import positive_int

__all__ = ['HELP', 'NAME', 'add_arguments', 'run']

NAME = 'synth'
HELP = 'write synthetic tabletop frames with ground truth'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``moransac synth`` to ``parser``."""
    parser.add_argument('--n', type=positive_int, required=True, help='number of frames')
    parser.add_argument('--seed', type=int, default=0, help='series seed')
    parser.add_argument('--out', type=Path, required=True, help='output folder')


def run(args: argparse.Namespace) -> int:
    """Write ``args.n`` frames of series ``args.seed`` into ``args.out``."""
    from moransac_core.synthetic import write_synthetic

    paths = write_synthetic(args.n, args.seed, args.out, progress=True)
    print(f'wrote {len(paths)} frames to {args.out}')
    return 0
