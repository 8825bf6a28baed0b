#!/usr/bin/env python3
"""
The DPC network's CPU forward pass in torch, ONNX Runtime and OpenVINO: speed and agreement.

    python scripts/bench_network_runtimes.py                      # 16384 points, 20 repeats
    python scripts/bench_network_runtimes.py --points 8192 --repeats 30 --frames-dir DIR

Needs ``pip install onnxruntime openvino onnx`` (not project requirements). Loads the shipped
checkpoint ``moransac_core/weights/dpc_rgbd.pt`` with its BatchNorm folded (as inference runs
it), builds the network input and neighbour hierarchy of a random ``--points`` subset of one
real frame (``--frames-dir``, default the bundled demo frames), and times only the forward
pass ``model(network_input, hierarchy)`` (the hierarchy is built once, outside the timing).

The model is exported with the legacy TorchScript exporter (``torch.onnx.export(...,
dynamo=False)``) through a wrapper whose inputs are the flat tensors (network input, then the
hierarchy's ``sample_index``, ``group_index``, ``interp_index``, ``interp_weight`` of each
level), with the point count N as a dynamic axis. ONNX Runtime runs that file on its CPU
execution provider with graph optimisation ``BASIC`` and ``ALL`` (``ALL`` is ORT's default);
OpenVINO reads the same file and compiles it for its default CPU plugin. Every runtime gets
``--threads`` intra-op threads (torch ``set_num_threads``, ORT ``intra_op_num_threads`` with
one inter-op thread, OpenVINO ``INFERENCE_NUM_THREADS``). Torch runs in float32 under
``inference_mode`` (what inference uses on a CPU without native bf16).

ORT's idle intra-op threads spin by default, which on a small machine takes the cores from
whatever runs next (here: the next runtime of the round, which then runs up to twice as
slow); the sessions run with ``session.intra_op.allow_spinning = 0`` unless ``--ort-spinning``.

Runs are interleaved, one of each runtime per round in a rotating order, so that load from
other processes hits all runtimes alike; the table gives median and 90th-percentile
milliseconds, the largest absolute difference of the votes from torch's, and the relative
error ``||votes - torch|| / ||torch||`` (Frobenius norms, network units). The last line is the
median over rounds of each runtime's time divided by torch's time in the same round, which
is less sensitive to load that changes from round to round.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from moransac_core.inference.onnx_network import FIELDS, FlatDPC
from moransac_core.model import load_checkpoint, prepare_input
from moransac_core.model.fold import fold_batch_norm
from moransac_core.model.ops import Hierarchy

WEIGHTS = Path(__file__).resolve().parents[1] / 'moransac_core' / 'weights' / 'dpc_rgbd.pt'


def flat_inputs(network_input: torch.Tensor, hierarchy: Hierarchy) -> dict[str, torch.Tensor]:
    """The wrapper's inputs by name, in its argument order."""
    named = {'network_input': network_input}
    for field in FIELDS:
        for level, tensor in enumerate(getattr(hierarchy, field)):
            named[f'{field}_{level}'] = tensor.contiguous()
    return named


def load_features(frames_dir: Path | None, points: int, frame: int, seed: int) -> np.ndarray:
    """A random sorted ``points``-row subset of one real frame's features (N, 9)."""
    from moransac_core.inference.frame import PipelineConfig, prepare_cloud
    from moransac_core.io.datasets import DEMO_FRAMES, iter_frames
    from moransac_core.io.frames import Frame

    frames = [f for _, f in iter_frames(frames_dir or DEMO_FRAMES) if isinstance(f, Frame)]
    if not frames:
        raise SystemExit(f'no readable frames under {frames_dir or DEMO_FRAMES}')
    features = prepare_cloud(frames[frame % len(frames)], PipelineConfig()).cloud.features(True)
    if len(features) < points:
        raise SystemExit(f'the frame has {len(features)} points, fewer than --points {points}')
    index = np.sort(np.random.default_rng(seed).choice(len(features), points, replace=False))
    return np.asarray(features[index], np.float32)


def export_onnx(wrapper: FlatDPC, inputs: dict[str, torch.Tensor], path: Path) -> None:
    """Export ``wrapper`` to ``path`` (TorchScript exporter, dynamic point count)."""
    dynamic = {'network_input': {1: 'points'}, 'interp_index_0': {1: 'points'},
               'interp_weight_0': {1: 'points'}, 'votes': {1: 'points'}}
    with warnings.catch_warnings():
        # The exporter's deprecation notice, and tracer warnings on the model's shape checks
        # (constant for a given level layout; N stays dynamic, as shapes are traced ops).
        warnings.simplefilter('ignore', DeprecationWarning)
        warnings.simplefilter('ignore', torch.jit.TracerWarning)
        torch.onnx.export(wrapper, tuple(inputs.values()), str(path), dynamo=False,
                          input_names=list(inputs), output_names=['votes'],
                          dynamic_axes=dynamic, opset_version=17)


def ort_runner(path: Path, feed: dict[str, np.ndarray], threads: int, level: str,
               spinning: bool) -> Callable[[], np.ndarray]:
    """An ONNX Runtime CPU session of ``path`` at graph optimisation ``level``."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    if not spinning:
        options.add_session_config_entry('session.intra_op.allow_spinning', '0')
    options.graph_optimization_level = getattr(ort.GraphOptimizationLevel, f'ORT_ENABLE_{level}')
    session = ort.InferenceSession(str(path), options, providers=['CPUExecutionProvider'])

    def run() -> np.ndarray:
        return session.run(None, feed)[0]

    return run


def openvino_runner(path: Path, feed: dict[str, np.ndarray], threads: int) -> tuple[
        Callable[[], np.ndarray], str]:
    """An OpenVINO CPU infer request of ``path``; also its effective settings, as text."""
    import openvino as ov

    core = ov.Core()
    compiled = core.compile_model(core.read_model(str(path)), 'CPU',
                                  {'INFERENCE_NUM_THREADS': threads})
    request = compiled.create_infer_request()
    settings = ', '.join(f'{key}={compiled.get_property(key)}' for key in (
        'INFERENCE_NUM_THREADS', 'INFERENCE_PRECISION_HINT', 'PERFORMANCE_HINT',
        'NUM_STREAMS'))

    def run() -> np.ndarray:
        request.infer(feed)
        return np.array(request.get_output_tensor(0).data)

    return run, settings


def percentile_ms(times: list[float], q: float) -> float:
    """The ``q``-th percentile of ``times`` (seconds) in milliseconds."""
    return float(np.percentile(np.asarray(times) * 1e3, q))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--points', type=int, default=16384, help='points N (default 16384)')
    parser.add_argument('--repeats', type=int, default=20,
                        help='timed runs per runtime, interleaved (default 20)')
    parser.add_argument('--warmup', type=int, default=3, help='untimed runs each (default 3)')
    parser.add_argument('--frames-dir', type=Path, default=None,
                        help='frames to take the cloud from (default: the bundled demo frames)')
    parser.add_argument('--frame', type=int, default=0, help='which frame (default 0)')
    parser.add_argument('--threads', type=int, default=2, help='intra-op threads (default 2)')
    parser.add_argument('--seed', type=int, default=0, help='subset seed (default 0)')
    parser.add_argument('--ort-spinning', action='store_true',
                        help="keep ORT's default of spinning idle threads (default: off)")
    parser.add_argument('--onnx', type=Path, default=None,
                        help='where to write the ONNX file (default: a temporary folder)')
    args = parser.parse_args()

    import onnx
    import onnxruntime as ort
    import openvino as ov

    torch.set_num_threads(args.threads)
    model, dpc, _ = load_checkpoint(WEIGHTS)
    fold_batch_norm(model)
    network_input, hierarchy = prepare_input(
        load_features(args.frames_dir, args.points, args.frame, args.seed), dpc)
    inputs = flat_inputs(network_input, hierarchy)
    feed = {name: tensor.numpy() for name, tensor in inputs.items()}
    wrapper = FlatDPC(model, len(hierarchy.sample_index)).eval()

    with tempfile.TemporaryDirectory() as folder:
        path = args.onnx or Path(folder) / 'dpc.onnx'
        with torch.inference_mode():
            export_onnx(wrapper, inputs, path)
        onnx.checker.check_model(str(path))

        def run_torch() -> np.ndarray:
            with torch.inference_mode():
                return model(network_input, hierarchy).numpy()

        openvino, ov_settings = openvino_runner(path, feed, args.threads)
        spin = args.ort_spinning
        runtimes: dict[str, tuple[str, Callable[[], np.ndarray]]] = {
            'torch (fp32, eager)': (torch.__version__, run_torch),
            'ONNX Runtime (opt BASIC)': (ort.__version__,
                                         ort_runner(path, feed, args.threads, 'BASIC', spin)),
            'ONNX Runtime (opt ALL)': (ort.__version__,
                                       ort_runner(path, feed, args.threads, 'ALL', spin)),
            'OpenVINO (CPU plugin)': (ov.__version__, openvino),
        }
        names = list(runtimes)
        outputs = {name: runtimes[name][1]() for name in names}
        for _ in range(args.warmup - 1):
            for name in names:
                runtimes[name][1]()
        times: dict[str, list[float]] = {name: [] for name in names}
        for round_ in range(args.repeats):
            shift = round_ % len(names)
            for name in names[shift:] + names[:shift]:
                start = time.perf_counter()
                runtimes[name][1]()
                times[name].append(time.perf_counter() - start)

    reference = outputs[names[0]].astype(np.float64)
    print(f'N = {args.points}, {args.repeats} interleaved runs each after {args.warmup} '
          f'warm-up, {args.threads} intra-op threads; onnx {onnx.__version__}, opset 17, '
          'TorchScript exporter, dynamic N; ORT thread spinning '
          f'{"on" if args.ort_spinning else "off"}')
    print(f'OpenVINO compiled with: {ov_settings}\n')
    print('| runtime | version | median ms | p90 ms | max abs diff | relative error |')
    print('|---|---|---:|---:|---:|---:|')
    for name in names:
        votes = outputs[name].astype(np.float64)
        if votes.shape != reference.shape:
            raise SystemExit(f'{name} returned shape {votes.shape}, torch {reference.shape}')
        diff = votes - reference
        relative = np.linalg.norm(diff) / np.linalg.norm(reference)
        print(f'| {name} | {runtimes[name][0]} | {percentile_ms(times[name], 50):.1f} | '
              f'{percentile_ms(times[name], 90):.1f} | {np.abs(diff).max():.2e} | '
              f'{relative:.2e} |')
    torch_times = np.asarray(times[names[0]])
    ratios = ', '.join(f'{name} {np.median(np.asarray(times[name]) / torch_times):.2f}'
                       for name in names[1:])
    print(f'\nMedian per-round time / torch time: {ratios}')


if __name__ == '__main__':
    main()
