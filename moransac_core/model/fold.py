"""
BatchNorm folded into the linear layers before it, for inference.

In eval mode a BatchNorm is the affine map ``y = γ (x - μ) / sqrt(σ² + ε) + β`` with its
running statistics. After a bias-free ``Linear`` ``x = W h`` that is one linear layer,
``y = (s W) h + (β - s μ)`` with ``s = γ / sqrt(σ² + ε)`` per output channel, so a folded
network runs one matmul and one bias add where it ran a matmul and a BatchNorm kernel (about a
quarter of a CPU forward pass). The shared-MLP layers of the backbone are all of this form:

* :class:`~moransac_core.model.backbone.SharedMLP`: ``Linear`` then ``_NormAct``;
* :class:`~moransac_core.model.backbone.SetAbstraction`: its first layer, whose weight is split
  into the coordinate and the feature columns (both are scaled; the bias goes with the
  coordinate part, which every grouped row gets once);
* :class:`~moransac_core.model.backbone.FeaturePropagation`: the coarse and the skip
  projections, which together are one linear layer on ``[interpolated, skip]`` (both scaled;
  the bias goes with the skip part).

The voting layers' BatchNorm comes after an activation and stays as it is.

:func:`fold_batch_norm` changes a model in place, for inference only: a folded model has no
BatchNorm left to train. ``test_model_fold.py`` holds its output to the unfolded model's.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from moransac_core.model.backbone import (
    FeaturePropagation,
    SetAbstraction,
    SharedMLP,
    _NormAct,
)

__all__ = ['fold_batch_norm', 'is_folded']


def _scale_shift(norm: nn.BatchNorm1d) -> tuple[torch.Tensor, torch.Tensor]:
    """Per channel ``s = γ / sqrt(σ² + ε)`` and ``β - s μ`` of ``norm``'s eval-mode map."""
    if norm.running_mean is None or norm.running_var is None:
        raise ValueError('a BatchNorm without running statistics cannot be folded')
    scale = norm.weight / torch.sqrt(norm.running_var + norm.eps)
    return scale, norm.bias - scale * norm.running_mean


def _fold(linears: tuple[nn.Linear, ...], bias_on: nn.Linear, norm_act: _NormAct) -> None:
    """Scale the rows of every linear by ``s``, give ``bias_on`` the shift, drop the norm."""
    norm = norm_act.norm
    if not isinstance(norm, nn.BatchNorm1d):
        return  # already folded
    scale, shift = _scale_shift(norm)
    for linear in linears:
        linear.weight.mul_(scale[:, None])
    if bias_on.bias is None:
        bias_on.bias = nn.Parameter(shift.clone())
    else:
        bias_on.bias.mul_(scale).add_(shift)
    norm_act.norm = nn.Identity()


@torch.no_grad()
def fold_batch_norm(model: nn.Module) -> nn.Module:
    """
    Fold every BatchNorm of ``model``'s shared MLPs into the linear layer before it.

    Works in place and returns ``model``, which must be in eval mode (the folded layers use
    the running statistics; a model in training mode normalises by the batch instead and
    cannot be folded). Folding twice changes nothing.
    """
    if model.training:
        raise ValueError('fold_batch_norm needs a model in eval mode (model.eval())')
    for module in model.modules():
        if isinstance(module, SharedMLP):
            layers: list[Any] = list(module.layers)
            for linear, norm_act in zip(layers[::2], layers[1::2], strict=True):
                _fold((linear,), linear, norm_act)
        elif isinstance(module, SetAbstraction):
            _fold((module.first,), module.first, module.first_norm)
        elif isinstance(module, FeaturePropagation):
            _fold((module.coarse, module.skip), module.skip, module.first_norm)
    return model


def is_folded(model: nn.Module) -> bool:
    """Whether no shared-MLP BatchNorm is left in ``model``."""
    return not any(isinstance(module, _NormAct) and isinstance(module.norm, nn.BatchNorm1d)
                   for module in model.modules())
