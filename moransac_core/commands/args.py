"""
The ``moransac`` command line's argument types and the options several sub-commands share.

Each type raises :class:`argparse.ArgumentTypeError` with what it expected, so that argparse
prints one line (``argument --n: expected a positive integer, got 'abc'``) and exits 2.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any, cast

from moransac_core.errors import MethodUnavailableError
from moransac_core.inference.frame import PipelineConfig
from moransac_core.inference.segmenter import PlaneSegmenter

__all__ = ['add_pipeline_options', 'first_available', 'float_triple', 'floats', 'make_method',
           'method_label', 'non_negative_int', 'pipeline_config', 'positive_float',
           'positive_int', 'split_list']


def split_list(text: str) -> list[str]:
    """Argparse type: ``a, b,,c`` -> ``['a', 'b', 'c']`` (empty items dropped)."""
    return [item.strip() for item in text.split(',') if item.strip()]


def floats(text: str) -> list[float]:
    """Argparse type: comma-separated numbers."""
    try:
        return [float(item) for item in split_list(text)]
    except ValueError as exc:
        message = f'expected comma-separated numbers, got {text!r}'
        raise argparse.ArgumentTypeError(message) from exc


def _integer(text: str, what: str) -> int:
    try:
        return int(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f'expected {what}, got {text!r}') from error


def positive_int(text: str) -> int:
    """Argparse type: an int > 0."""
    value = _integer(text, 'a positive integer')
    if value <= 0:
        raise argparse.ArgumentTypeError(f'expected a positive integer, got {text}')
    return value


def non_negative_int(text: str) -> int:
    """Argparse type: an int >= 0."""
    value = _integer(text, 'a non-negative integer')
    if value < 0:
        raise argparse.ArgumentTypeError(f'expected a non-negative integer, got {text}')
    return value


def positive_float(text: str) -> float:
    """Argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f'expected a number > 0, got {text!r}') from error
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f'expected a number > 0, got {text}')
    return value


def float_triple(text: str) -> tuple[float, float, float]:
    """Argparse type: ``x,y,z``, three finite numbers."""
    try:
        values = tuple(float(v) for v in text.split(','))
    except ValueError as error:
        raise argparse.ArgumentTypeError(f'expected x,y,z numbers, got {text!r}') from error
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f'expected three finite numbers x,y,z, got {text!r}')
    return values[0], values[1], values[2]


def add_pipeline_options(parser: argparse.ArgumentParser) -> None:
    """Add the frame pipeline's and the segmenters' options, shared by the frame commands."""
    from moransac_core.geometry.cloud import NORMAL_METHODS
    from moransac_core.inference.config import RUNTIMES, MORansacConfig
    from moransac_core.inference.precision import PRECISIONS

    defaults = PipelineConfig()
    parser.add_argument('--num-points', type=positive_int, default=defaults.num_points,
                        help='points sampled per frame')
    parser.add_argument('--sample-seed', type=int, default=defaults.seed,
                        help='seed of the point sampling')
    parser.add_argument('--weights', type=Path, default=None,
                        help='DPC checkpoint for mo-ransac (default: the shipped weights)')
    parser.add_argument('--precision', choices=PRECISIONS, default=MORansacConfig().precision,
                        help="the DPC network's precision; auto: bf16 only where the CPU has "
                        'AMX-BF16, else fp32 (decided by the CPU, never by a timing)')
    parser.add_argument('--runtime', choices=RUNTIMES, default=MORansacConfig().runtime,
                        help="what runs the DPC network's forward pass; auto: ONNX Runtime "
                        'for fp32 on the CPU where it is installed, else torch')
    parser.add_argument('--normals', choices=NORMAL_METHODS, default=defaults.normals,
                        help='normals from the depth image (image) or from the nearest '
                        'samples (open3d)')
    from moransac_core.inference.pair_join import SWITCH

    parser.add_argument('--learned-merge', choices=SWITCH, default='auto',
                        help='the learned merge decision of mo-ransac (pair_join); auto: with '
                        'the network (mo-ransac, mo-ransac-depth), not for fps-postprocess; '
                        'always / never: for every learned method')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')


def method_label(args: argparse.Namespace, name: str) -> str:
    """Return the name a method's results go under (``--learned-merge always/never`` marked)."""
    from moransac_core.inference.methods import LEARNED_METHODS

    choice = getattr(args, 'learned_merge', 'auto')
    if choice == 'auto' or name not in LEARNED_METHODS:
        return name
    return f'{name} learned-merge={choice}'


def pipeline_config(args: argparse.Namespace) -> PipelineConfig:
    """Return the :class:`PipelineConfig` of :func:`add_pipeline_options`' arguments."""
    return PipelineConfig(num_points=args.num_points, seed=args.sample_seed,
                          normals=args.normals)


_PRECISIONS_SHOWN: set[str] = set()


def make_method(args: argparse.Namespace, name: str) -> PlaneSegmenter:
    """
    Build the segmenter ``name`` with the command line's seed, weights, precision and runtime.

    A learned method's network precision (``--precision auto`` resolves it by the CPU) is
    printed once on stderr unless ``--quiet``.
    """
    from moransac_core.inference.methods import make_segmenter
    from moransac_core.inference.pair_join import SWITCH, PairJoinConfig

    enabled = SWITCH[getattr(args, 'learned_merge', 'auto')]
    segmenter = make_segmenter(name, seed=args.sample_seed, weights=args.weights,
                               precision=args.precision, runtime=args.runtime,
                               pair_join=PairJoinConfig(enabled=enabled))
    choice = getattr(segmenter, 'precision', None)
    if choice is not None and not args.quiet:
        line = (f'network precision {choice.precision} (--precision {choice.requested}): '
                f'{choice.reason}; runtime {cast(Any, segmenter).runtime} '
                f'(--runtime {args.runtime})')
        if line not in _PRECISIONS_SHOWN:
            _PRECISIONS_SHOWN.add(line)
            print(line, file=sys.stderr)
    return segmenter


def first_available(preference: Iterable[str], args: argparse.Namespace
                    ) -> tuple[str, PlaneSegmenter]:
    """Return the first method of ``preference`` that can run; the last one's error propagates."""
    names = list(preference)
    for name in names[:-1]:
        try:
            return name, make_method(args, name)
        except MethodUnavailableError:
            continue
    return names[-1], make_method(args, names[-1])
