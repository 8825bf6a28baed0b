"""
Bad DPC checkpoints and devices beyond test_model.py's table: a pickle that runs code, an
unknown or absent device, the weights of the other variant (see docs/BAD_INPUT.md).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch

from moransac_core.errors import ConfigError, MethodUnavailableError
from moransac_core.model import DPCConfig, DPCNet, load_checkpoint, save_checkpoint
from moransac_core.model.errors import CheckpointError

WEIGHTS = Path(__file__).resolve().parents[1] / 'moransac_core' / 'weights'
SMALL = DPCConfig(
    sa_centroids=(256, 64, 16, 8), sa_neighbours=(16, 16, 8, 4),
    sa_mlps=((16, 16, 32), (32, 32, 64), (64, 64, 64), (64, 64, 64)),
    fp_mlps=((64, 64), (64, 64), (64, 128), (128, 128)), vote_hidden=32)


class _RunsCode:
    """Unpickling this would create ``marker``: weights_only must refuse it first."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f'touch {self.marker}',))


@pytest.fixture
def checkpoint(tmp_path: Path) -> Path:
    model = DPCNet(SMALL)
    return save_checkpoint(tmp_path / 'small.pt', model)


def test_a_pickle_that_would_run_code_is_refused_unrun(tmp_path: Path) -> None:
    marker = tmp_path / 'ran'
    path = tmp_path / 'evil.pt'
    torch.save({'format': 'moransac.dpc', 'payload': _RunsCode(marker)}, path)
    with pytest.raises(CheckpointError, match='objects other than tensors') as caught:
        load_checkpoint(path)
    assert '\n' not in str(caught.value) and str(path) in str(caught.value)
    assert not marker.exists()


@pytest.mark.parametrize('device, match', [
    ('tpu', "unknown torch device 'tpu'"),
    ('cuda:x', 'unknown torch device'),
])
def test_unknown_device_is_named_not_blamed_on_the_file(checkpoint: Path, device: str,
                                                        match: str) -> None:
    with pytest.raises(CheckpointError, match=match) as caught:
        load_checkpoint(checkpoint, device)
    assert 'corrupt' not in str(caught.value)


@pytest.mark.skipif(torch.cuda.is_available(), reason='this machine has CUDA')
def test_cuda_without_cuda_is_named(checkpoint: Path) -> None:
    with pytest.raises(CheckpointError, match='not available on this machine'):
        load_checkpoint(checkpoint, 'cuda')


@pytest.mark.parametrize('variant, weights, match', [
    ('rgbd', 'dpc_depth.pt', "takes 6-D points, variant 'rgbd' needs 9-D"),
    ('depth', 'dpc_rgbd.pt', "takes 9-D points, variant 'depth' needs 6-D"),
])
def test_weights_of_the_other_variant(variant: str, weights: str, match: str) -> None:
    from moransac_core.inference import MORansacConfig, MORansacSegmenter

    path = WEIGHTS / weights
    if not path.is_file():
        pytest.skip(f'{path} not shipped')
    with pytest.raises(ConfigError, match=match) as caught:
        MORansacSegmenter(MORansacConfig(variant=variant, weights_path=path), seed=0)
    assert '\n' not in str(caught.value) and str(path) in str(caught.value)


def test_bad_device_for_the_segmenter_is_one_line() -> None:
    from moransac_core.inference import MORansacConfig, MORansacSegmenter

    if not (WEIGHTS / 'dpc_rgbd.pt').is_file():
        pytest.skip('no shipped weights')
    with pytest.raises(MethodUnavailableError, match="unknown torch device 'tpu'") as caught:
        MORansacSegmenter(MORansacConfig(device='tpu'), seed=0)
    assert '\n' not in str(caught.value)
