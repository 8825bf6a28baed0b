"""
The ``moransac`` command and its sub-commands.

The sub-commands: synthetic data, segmentation, evaluation, training, benchmarks, grasping,
calibration and the demo (one module a sub-command in :mod:`moransac_core.commands`).

Every expected failure is one line on stderr naming the input and the problem; a bad frame in a
batch is reported and skipped, and the exit status is 1 at the end.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import cast

from moransac_core.errors import MoransacError

__all__ = ['build_parser', 'main']


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of every sub-command."""
    from moransac_core.commands import COMMANDS

    parser = argparse.ArgumentParser(
        prog='moransac', description='Multi-Object RANSAC plane clustering for cluttered scenes.')
    sub = parser.add_subparsers(dest='command', required=True)
    for command in COMMANDS:
        command.add_arguments(sub.add_parser(command.NAME, help=command.HELP))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``moransac`` command line; returns the exit status."""
    from moransac_core.commands import command

    args = build_parser().parse_args(argv)
    try:
        return cast(int, command(args.command).run(args))
    except MoransacError as exc:
        print(f'moransac {args.command}: {exc}', file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. --out naming an existing file, a full disk
        print(f'moransac {args.command}: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'moransac {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
