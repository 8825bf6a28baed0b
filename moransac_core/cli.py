"""
The ``moransac`` command: synthetic data, segmentation, evaluation, training, benchmarks and
the demo.

Every expected failure is one line on stderr naming the input and the problem; a bad frame in a
batch is reported and skipped, and the exit status is 1 at the end.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from moransac_core.errors import MoransacError


def _split_list(text: str) -> list[str]:
    return [item.strip() for item in text.split(',') if item.strip()]


def _floats(text: str) -> list[float]:
    try:
        return [float(item) for item in _split_list(text)]
    except ValueError as exc:
        message = f'expected comma-separated numbers, got {text!r}'
        raise argparse.ArgumentTypeError(message) from exc


def _positive_int(text: str) -> int:
    value = int(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f'expected a positive integer, got {text}')
    return value


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of every sub-command."""
    from moransac_core.grasp import STRATEGIES, GraspConfig
    from moransac_core.methods import METHODS

    parser = argparse.ArgumentParser(
        prog='moransac', description='Multi-Object RANSAC plane clustering for cluttered scenes.')
    sub = parser.add_subparsers(dest='command', required=True)

    synth = sub.add_parser('synth', help='write synthetic tabletop frames with ground truth')
    synth.add_argument('--n', type=_positive_int, required=True, help='number of frames')
    synth.add_argument('--seed', type=int, default=0, help='series seed')
    synth.add_argument('--out', type=Path, required=True, help='output folder')

    segment = sub.add_parser('segment', help='segment frame files into plane instances')
    segment.add_argument('frames', nargs='+', type=Path,
                         help='frame .npz files, NNNN-color.png halves of PNG pairs (with '
                         'camera_params.json beside them) or folders of either; writes '
                         'OUT/<frame name>.npz')
    segment.add_argument('--method', choices=METHODS, default='mo-ransac')
    segment.add_argument('--out', type=Path, required=True, help='output folder')
    segment.add_argument('--overlay', action='store_true', help='also write an overlay PNG')
    _add_pipeline_options(segment)

    evaluate = sub.add_parser('eval', help='score methods against ground-truth plane labels')
    source = evaluate.add_mutually_exclusive_group(required=True)
    source.add_argument('--frames', type=Path, help='folder (or file) of labelled frames')
    source.add_argument('--synthetic', type=_positive_int, metavar='N',
                        help='generate N synthetic frames in memory')
    evaluate.add_argument('--seed', type=int, default=1, help='synthetic series seed')
    evaluate.add_argument('--methods', type=_split_list, default=None,
                          help=f'comma-separated, from {",".join(METHODS)} (default: all usable)')
    evaluate.add_argument('--voxel', type=_floats, default=[0.005],
                          help='voxel size(s) in metres, comma-separated for a sweep')
    evaluate.add_argument('--json', type=Path, default=None, help='write all results as JSON')
    evaluate.add_argument('--include', type=Path, action='append', default=None,
                          help='add the methods of an earlier --json report of the same '
                          'frames to the tables, JSON and plot (repeatable)')
    evaluate.add_argument('--plot', type=Path, default=None,
                          help='write a PNG of RI/SC/VOI against voxel size')
    _add_pipeline_options(evaluate)

    train = sub.add_parser('train', help='train the DPC network, self-supervised')
    train.add_argument('--config', type=Path, required=True, help='config/train/*.yaml')
    train.add_argument('--out', type=Path, default=None,
                       help='run folder (default: out/train/<config name>)')
    train.add_argument('--resume', action='store_true', help='continue from the last checkpoint')

    bench = sub.add_parser('bench', help='benchmarks: stage times, merge scaling, real-frame '
                           'quality (docs/BENCHMARKS.md)')
    bench.add_argument('what', choices=('stages', 'merge', 'lab', 'grasp', 'precision'),
                       help='stages: median ms per stage; merge: merge time at --sizes points '
                       '(each --methods entry; mo-ransac, mo-ransac-depth, fps-postprocess); '
                       'lab: label-free quality on --frames; grasp: suction target selection '
                       'time per strategy; precision: one network pass in fp32 and bf16 at '
                       '--sizes points, and what --precision chose')
    bench.add_argument('--methods', type=_split_list, default=['mo-ransac'],
                       help='comma-separated method names')
    bench.add_argument('--frames', type=Path, default=None,
                       help='frame folder (default: the bundled lab frames)')
    bench.add_argument('--limit', type=_positive_int, default=None, help='use the first N frames')
    bench.add_argument('--repeats', type=_positive_int, default=3, help='timed runs per frame')
    bench.add_argument('--sizes', type=_split_list, default=None,
                       help='point counts of `bench merge` (default 8192,32768,131072) and '
                       '`bench precision` (default 4096,11000,32768: a part of a 32k cloud '
                       'is about 11000)')
    bench.add_argument('--resolutions', type=_split_list, default=None,
                       help='stages only: time --limit (default 5) synthetic frames rendered '
                       'at each of these sizes instead of --frames, e.g. '
                       '640x480,848x480,1280x720 (the RealSense streams)')
    bench.add_argument('--json', type=Path, default=None, help='also write the rows as JSON')
    _add_pipeline_options(bench)

    grasp = sub.add_parser('grasp', help='a suction target for a frame, or a JSON-lines '
                           'service of them (--serve)')
    grasp.add_argument('frame', nargs='?', type=Path, default=None,
                       help='frame .npz file, NNNN-color.png of a PNG pair, or a folder of '
                       'frames (one JSON line each)')
    grasp.add_argument('--serve', action='store_true',
                       help='answer JSON lines {"frame": PATH} from stdin on stdout')
    from moransac_core.grasp_bench.normal_std import METHOD as NORMAL_STD

    grasp.add_argument('--method', choices=(*METHODS, NORMAL_STD), default='mo-ransac',
                       help=f"a plane method, or {NORMAL_STD} (SuctionNet-1Billion's "
                       'training-free baseline: no segments, so no --strategy other than '
                       'the default; cluster and height_m are null)')
    grasp.add_argument('--strategy', choices=STRATEGIES, default=GraspConfig().strategy)
    grasp.add_argument('--cup-radius-m', type=float, default=GraspConfig().cup_radius_m,
                       help='suction cup rim radius')
    _add_pipeline_options(grasp)

    from moransac_core.grasp_bench.command import add_arguments as add_grasp_bench_arguments

    add_grasp_bench_arguments(sub.add_parser(
        'grasp-bench', help='simulated suction grasp benchmark (Tables II and III of the paper)'))

    from moransac_core.calibration.command import add_arguments as add_calibrate_arguments

    add_calibrate_arguments(sub.add_parser(
        'calibrate', help='hand-eye calibration of the wrist camera with a ChArUco board '
        '(docs/HAND_EYE.md)'))

    demo = sub.add_parser('demo', help='segment the bundled real lab frames, write overlays')
    demo.add_argument('--frames', type=Path, default=None, help='frame folder (default: lab)')
    demo.add_argument('--method', choices=METHODS, default=None,
                      help='default: the best method available')
    demo.add_argument('--out', type=Path, default=Path('out/demo'))
    _add_pipeline_options(demo)
    return parser


def _add_pipeline_options(parser: argparse.ArgumentParser) -> None:
    from moransac_core.geometry.cloud import NORMAL_METHODS
    from moransac_core.inference.config import RUNTIMES, MORansacConfig
    from moransac_core.pipeline import PipelineConfig
    from moransac_core.precision import PRECISIONS

    defaults = PipelineConfig()
    parser.add_argument('--num-points', type=_positive_int, default=defaults.num_points,
                        help='points sampled per frame')
    parser.add_argument('--sample-seed', type=int, default=defaults.seed,
                        help='seed of the point sampling')
    parser.add_argument('--weights', type=Path, default=None,
                        help='DPC checkpoint for mo-ransac (default: the shipped weights)')
    parser.add_argument('--precision', choices=PRECISIONS, default=MORansacConfig().precision,
                        help="the DPC network's precision; auto: bf16 only where the CPU has "
                        'native bf16 (AMX, AVX512_BF16) and it measures faster, else fp32')
    parser.add_argument('--runtime', choices=RUNTIMES, default=MORansacConfig().runtime,
                        help="what runs the DPC network's forward pass; auto: ONNX Runtime "
                        'for fp32 on the CPU where it is installed, else torch')
    parser.add_argument('--normals', choices=NORMAL_METHODS, default=defaults.normals,
                        help='normals from the depth image (image) or from the nearest '
                        'samples (open3d)')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``moransac`` command line; returns the exit status."""
    args = build_parser().parse_args(argv)
    from moransac_core import commands
    from moransac_core.calibration import command as calibrate
    from moransac_core.grasp_bench import command as grasp_bench

    handler = {
        'synth': commands.synth, 'segment': commands.segment,
        'eval': commands.evaluate, 'demo': commands.demo, 'train': commands.train_model,
        'bench': commands.bench, 'grasp': commands.grasp,
        'grasp-bench': grasp_bench.run, 'calibrate': calibrate.run,
    }[args.command]
    try:
        return handler(args)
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
