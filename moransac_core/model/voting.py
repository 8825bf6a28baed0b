"""
The voting layers of DPC: a vote Δx in R^3 per point, so that ``p = x + Δx``.

The paper (Sec. III-B): "The voting layers consist of two fully connected linear networks
that produce 3-dimensional features for every point. [...] Each voting layer is followed by
a non-linear network, and the final nonlinear network is succeeded by a 1D BatchNorm layer."
This module follows that order literally::

    Linear(feature_dim, vote_hidden) -> act -> Linear(vote_hidden, 3) -> act -> BatchNorm1d(3)

Ambiguities, and what is done here:

* The non-linearity is not named; both default to ReLU (configurable). A ReLU before the last
  BatchNorm makes each vote coordinate bounded below (``beta - gamma * mean / std``); points
  whose three pre-activations are all negative all move by the same constant offset, which
  leaves their relative geometry, and so eq. 1, unchanged.
* Whether the first layer has its own BatchNorm (VoteNet's voting module has) is not said; it
  has none here, as the text mentions a single BatchNorm.
* The BatchNorm's weight starts at ``DPCConfig.vote_init_scale`` (0.01), not 1: see there.
* The BatchNorm normalises each of the 3 vote channels over all points of the batch, so in
  eval mode it applies the running statistics: votes are an affine function of the last
  activations and do not depend on the other clouds in the batch.
"""

from __future__ import annotations

from typing import cast

import torch
from torch import nn

from moransac_core.model.config import DPCConfig

__all__ = ['VotingLayers', 'make_activation']


def make_activation(name: str) -> nn.Module:
    """Return the non-linearity called ``name`` (see ``config.ACTIVATIONS``)."""
    modules: dict[str, type[nn.Module]] = {
        'relu': nn.ReLU, 'leaky_relu': nn.LeakyReLU, 'tanh': nn.Tanh, 'gelu': nn.GELU,
        'identity': nn.Identity,
    }
    if name not in modules:
        raise ValueError(f'unknown activation {name!r}; expected one of {sorted(modules)}')
    return modules[name]()


class VotingLayers(nn.Module):
    """Per-point features (B, N, feature_dim) to votes Δx (B, N, 3) in network units."""

    def __init__(self, config: DPCConfig) -> None:
        super().__init__()
        self.fc1 = nn.Linear(config.feature_dim, config.vote_hidden)
        self.act1 = make_activation(config.vote_activation)
        self.fc2 = nn.Linear(config.vote_hidden, 3)
        self.act2 = make_activation(config.vote_output_activation)
        self.norm = nn.BatchNorm1d(3, momentum=config.bn_momentum)
        nn.init.constant_(self.norm.weight, config.vote_init_scale)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """Return the votes Δx (B, N, 3) of ``features`` (B, N, feature_dim)."""
        batch, points, _ = features.shape
        h = self.act2(self.fc2(self.act1(self.fc1(features))))  # (B, N, 3)
        return cast(torch.Tensor,
                    self.norm(h.reshape(batch * points, 3)).reshape(batch, points, 3))
