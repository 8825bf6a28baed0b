"""
The DPC network's forward pass through ONNX Runtime (CPU), exported from the loaded model.

On the 2-core Machine A ONNX Runtime runs the folded RGB-D network at 16384 points in about
0.7x torch's time, and keeps its speed when another process takes a core, where torch's
OpenMP threads wait for each other at every layer (200-800 ms against 50-90 ms;
``scripts/bench_network_runtimes.py``, docs/BENCHMARKS.md). OpenVINO measured about as fast
but is the heavier install.

:class:`OnnxNetwork` exports the model it is given (BatchNorm folded, eval mode) with the
TorchScript exporter into memory, once per load (about a second): inputs the network input
and the neighbour hierarchy's tensors, level by level, with the point count N dynamic, so any
N the segmenter feeds runs through one session. Idle intra-op threads do not spin (ONNX
Runtime's default spin takes the cores from the rest of the pipeline). ``test_onnx_network.py``
holds its votes to torch's.
"""

from __future__ import annotations

import io
import warnings
from typing import cast

import numpy as np
import torch
from torch import nn

from moransac_core.model.config import DPCConfig
from moransac_core.model.network import DPCNet
from moransac_core.model.ops import Hierarchy, build_hierarchy

__all__ = ['FIELDS', 'FlatDPC', 'OnnxNetwork', 'onnxruntime_version']

FIELDS = ('sample_index', 'group_index', 'interp_index', 'interp_weight')
"""The hierarchy's tensors in the exported model's inputs, each level by level."""
_OPSET = 17


def onnxruntime_version() -> str | None:
    """
    Return the installed ONNX Runtime's version, or None where it is not installed.

    None also where ``onnx``, which torch's exporter needs, is not installed.
    """
    try:
        import onnx  # noqa: F401
        import onnxruntime
    except ImportError:
        return None
    return str(onnxruntime.__version__)


class FlatDPC(nn.Module):
    """``DPCNet`` with flat tensor inputs: the network input, then the hierarchy by field."""

    def __init__(self, model: DPCNet, levels: int) -> None:
        super().__init__()
        self.model = model
        self.levels = levels

    def forward(self, network_input: torch.Tensor, *tensors: torch.Tensor) -> torch.Tensor:
        n = self.levels
        return cast('torch.Tensor', self.model(network_input, Hierarchy(
            *(tuple(tensors[i * n:(i + 1) * n]) for i in range(len(FIELDS))))))


def _flat(network_input: torch.Tensor, hierarchy: Hierarchy) -> dict[str, np.ndarray]:
    feed = {'network_input': network_input.detach().cpu().numpy().astype(np.float32)}
    for field in FIELDS:
        for level, tensor in enumerate(getattr(hierarchy, field)):
            feed[f'{field}_{level}'] = np.ascontiguousarray(tensor.cpu().numpy())
    return feed


class OnnxNetwork:
    """
    An ONNX Runtime CPU session of ``model`` (a folded :class:`DPCNet` in eval mode).

    Parameters
    ----------
    model : The network, on the CPU.
    config : Its :class:`DPCConfig` (level layout, input channels).
    threads : Intra-op threads; None: ONNX Runtime's default (the physical cores).

    Raises ImportError where onnxruntime is not installed.
    """

    def __init__(self, model: DPCNet, config: DPCConfig, threads: int | None = None) -> None:
        import onnxruntime as ort

        levels = len(config.sa_centroids)
        rng = np.random.default_rng(0)
        n = config.min_points
        xyz = np.column_stack([rng.uniform(-3, 3, (n, 2)), rng.uniform(6, 9, n)])
        example = torch.from_numpy(np.concatenate(
            [xyz, rng.uniform(0, 1, (n, config.in_channels - 3))], axis=1).astype(
                np.float32)).unsqueeze(0)
        feed = _flat(example, build_hierarchy(xyz, config))
        names = list(feed)
        buffer = io.BytesIO()
        with warnings.catch_warnings(), torch.inference_mode():
            # The exporter's deprecation notice, and tracer warnings on the model's shape
            # checks (constant for a level layout; N stays dynamic).
            warnings.simplefilter('ignore', DeprecationWarning)
            warnings.simplefilter('ignore', torch.jit.TracerWarning)  # type: ignore[attr-defined]
            torch.onnx.export(
                FlatDPC(model, levels).eval(), tuple(torch.from_numpy(a) for a in feed.values()),
                buffer,  # type: ignore[arg-type]  # the exporter takes a file-like object too
                dynamo=False, input_names=names, output_names=['votes'],
                dynamic_axes={'network_input': {1: 'points'}, 'interp_index_0': {1: 'points'},
                              'interp_weight_0': {1: 'points'}, 'votes': {1: 'points'}},
                opset_version=_OPSET)
        options = ort.SessionOptions()
        if threads is not None:
            options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        options.add_session_config_entry('session.intra_op.allow_spinning', '0')
        options.log_severity_level = 3  # errors only
        self.session = ort.InferenceSession(buffer.getvalue(), options,
                                            providers=['CPUExecutionProvider'])
        self.version = str(ort.__version__)

    def __call__(self, network_input: torch.Tensor, hierarchy: Hierarchy) -> np.ndarray:
        """Votes (1, N, 3) float32 of ``network_input`` (1, N, C) with its ``hierarchy``."""
        return cast('np.ndarray', self.session.run(None, _flat(network_input, hierarchy))[0])
