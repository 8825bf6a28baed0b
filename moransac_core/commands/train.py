"""``moransac train``: self-supervised DPC training from a YAML recipe."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ['HELP', 'NAME', 'add_arguments', 'run']

NAME = 'train'
HELP = 'train the DPC network, self-supervised'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``moransac train`` to ``parser``."""
    parser.add_argument('--config', type=Path, required=True, help='config/train/*.yaml')
    parser.add_argument('--out', type=Path, default=None,
                        help='run folder (default: out/train/<config name>)')
    parser.add_argument('--resume', action='store_true',
                        help='continue from the last checkpoint')


def run(args: argparse.Namespace) -> int:
    """Train the recipe ``args.config`` into ``args.out``; print the weights' path."""
    from moransac_core.training import load_train_config, train

    config = load_train_config(args.config)
    out = args.out or Path('out/train') / args.config.stem
    checkpoint = train(config, out, resume=args.resume)
    print(f'trained weights: {checkpoint}')
    return 0
