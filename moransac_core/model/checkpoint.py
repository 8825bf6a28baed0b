"""
Save and load DPC checkpoints: weights, the config that built them, and caller extras.

A checkpoint is a ``torch.save`` file of plain values only, so it loads with
``torch.load(weights_only=True)`` (no code runs on load)::

    {'format': 'moransac.dpc', 'version': 1, 'moransac_version': '0.1.0',
     'config': DPCConfig.to_dict(), 'state_dict': {...}, 'state_sha256': '...',
     'extra': {...}}

``state_sha256`` digests every tensor's name, dtype, shape and bytes, because a damaged file
can still unpickle (PyTorch does not check the zip CRCs). Every failure to load raises
:class:`~moransac_core.model.errors.CheckpointError` with a one-line message.
"""

from __future__ import annotations

import hashlib
import os
import pickle
from pathlib import Path
from typing import Any

import torch

from moransac_core import __version__
from moransac_core.errors import ConfigError
from moransac_core.model.config import DPCConfig
from moransac_core.model.errors import CheckpointError
from moransac_core.model.network import DPCNet

__all__ = ['FORMAT', 'VERSION', 'load_checkpoint', 'save_checkpoint', 'state_digest']

FORMAT = 'moransac.dpc'
"""Value of the ``format`` key that marks a DPC checkpoint."""

VERSION = 1
"""Layout version written; files of a later version are refused."""

_PLAIN = (type(None), bool, int, float, str)


def _check_plain(value: object, where: str) -> None:
    """Reject what ``torch.load(weights_only=True)`` would refuse (or could not rebuild)."""
    if isinstance(value, (*_PLAIN, torch.Tensor)):
        return
    if isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            _check_plain(item, f'{where}[{i}]')
        return
    if isinstance(value, dict):
        for key, item in value.items():
            if not isinstance(key, (str, int)):
                raise CheckpointError(f'{where} has a key of type {type(key).__name__}; '
                                      'use str or int keys')
            _check_plain(item, f'{where}[{key!r}]')
        return
    raise CheckpointError(f'{where} is a {type(value).__name__}; a checkpoint holds only '
                          'None, bool, int, float, str, lists, tuples, dicts and tensors')


def state_digest(state_dict: dict[str, torch.Tensor]) -> str:
    """SHA-256 over the names, dtypes, shapes and bytes of a state dict's tensors."""
    digest = hashlib.sha256()
    for name in sorted(state_dict):
        tensor = state_dict[name].detach().to('cpu').contiguous()
        digest.update(f'{name}|{tensor.dtype}|{tuple(tensor.shape)}|'.encode())
        digest.update(tensor.reshape(-1).view(torch.uint8).numpy().tobytes())
    return digest.hexdigest()


def save_checkpoint(path: str | os.PathLike[str], model: DPCNet,
                    config: DPCConfig | None = None,
                    extra: dict[str, Any] | None = None) -> Path:
    """
    Write ``model``'s weights, its config and ``extra`` to ``path`` (atomically).

    ``config`` defaults to ``model.config`` and must equal it. ``extra`` (epoch, optimiser
    state, metrics, ...) may hold None, bool, int, float, str, lists, tuples, dicts with str
    or int keys, and tensors. The parent folder is created if needed. Returns the path.
    """
    config = model.config if config is None else config
    if config != model.config:
        raise CheckpointError("save_checkpoint: config differs from the model's own config")
    extra = {} if extra is None else extra
    if not isinstance(extra, dict):
        raise CheckpointError(f'extra must be a dict, got {type(extra).__name__}')
    _check_plain(extra, 'extra')
    state = {name: tensor.detach().to('cpu') for name, tensor in model.state_dict().items()}
    payload = {
        'format': FORMAT, 'version': VERSION, 'moransac_version': __version__,
        'config': config.to_dict(), 'state_dict': state, 'state_sha256': state_digest(state),
        'extra': extra,
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f'.{path.name}.{os.getpid()}.partial')
    try:
        torch.save(payload, partial)
        os.replace(partial, path)
    finally:
        partial.unlink(missing_ok=True)
    return path


def _check_device(device: torch.device | str) -> None:
    """Refuse a device torch does not know or this machine lacks, before reading the file."""
    try:
        parsed = torch.device(device)
    except (RuntimeError, TypeError) as error:
        raise CheckpointError(f'unknown torch device {device!r} (use cpu, cuda or cuda:N)') \
            from error
    if parsed.type == 'cuda' and not torch.cuda.is_available():
        raise CheckpointError(f'torch device {device!r} is not available on this machine '
                              '(no CUDA)')


def _read(path: Path, device: torch.device | str) -> dict[str, Any]:
    _check_device(device)
    if not path.exists():
        raise CheckpointError(f'checkpoint {path} does not exist')
    if not path.is_file():
        raise CheckpointError(f'checkpoint {path} is not a file')
    try:
        payload = torch.load(path, map_location=device, weights_only=True)
    except pickle.UnpicklingError as error:
        raise CheckpointError(f'checkpoint {path} is corrupt or holds objects other than '
                              'tensors and plain values (not a moransac checkpoint)') from error
    except Exception as error:  # torch.load raises RuntimeError, EOFError, KeyError, ...
        raise CheckpointError(f'checkpoint {path} is corrupt or not a PyTorch file '
                              f'({type(error).__name__})') from error
    if not isinstance(payload, dict) or payload.get('format') != FORMAT:
        raise CheckpointError(f'checkpoint {path} is not a moransac DPC checkpoint (no '
                              f'format={FORMAT!r} marker)')
    version = payload.get('version')
    if not isinstance(version, int) or version > VERSION:
        raise CheckpointError(f'checkpoint {path} has format version {version!r}; this '
                              f'moransac reads versions up to {VERSION}')
    missing = [key for key in ('config', 'state_dict', 'state_sha256') if key not in payload]
    if missing:
        raise CheckpointError(f'checkpoint {path} lacks {", ".join(missing)}')
    return payload


def _check_fit(path: Path, model: DPCNet, state: object) -> None:
    if not isinstance(state, dict) or not all(isinstance(t, torch.Tensor)
                                              for t in state.values()):
        raise CheckpointError(f'checkpoint {path} has a state_dict that is not a dict of '
                              'tensors')
    expected = model.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    if missing or unexpected:
        raise CheckpointError(f'checkpoint {path} does not match its config: '
                              f'{len(missing)} missing tensors (first {missing[:1]}), '
                              f'{len(unexpected)} unexpected (first {unexpected[:1]})')
    for name, tensor in expected.items():
        if state[name].shape != tensor.shape:
            raise CheckpointError(f'checkpoint {path} does not match its config: {name} has '
                                  f'shape {tuple(state[name].shape)}, the config gives '
                                  f'{tuple(tensor.shape)}')


def load_checkpoint(path: str | os.PathLike[str], device: torch.device | str = 'cpu') -> tuple[
        DPCNet, DPCConfig, dict[str, Any]]:
    """
    Load a checkpoint written by :func:`save_checkpoint`.

    Returns ``(model, config, extra)`` with the model on ``device`` in eval mode. Raises
    :class:`~moransac_core.model.errors.CheckpointError` if the file is missing, corrupt,
    not a moransac DPC checkpoint, or its weights do not fit its config.
    """
    path = Path(path)
    payload = _read(path, device)
    try:
        config = DPCConfig.from_dict(payload['config'])
    except (ConfigError, TypeError) as error:
        raise CheckpointError(f'checkpoint {path} has an invalid config: {error}') from error
    model = DPCNet(config)
    state = payload['state_dict']
    _check_fit(path, model, state)
    if state_digest(state) != payload['state_sha256']:
        raise CheckpointError(f'checkpoint {path} is corrupt: its weights do not match their '
                              'SHA-256 digest')
    model.load_state_dict(state)
    extra = payload.get('extra', {})
    return model.to(device).eval(), config, extra if isinstance(extra, dict) else {}
