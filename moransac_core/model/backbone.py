"""
PointNet++ single-scale-grouping backbone in plain PyTorch, channels last.

Set abstraction (SA) gathers each centroid's neighbours, concatenates their coordinates
relative to the centroid with their features, runs a shared MLP (Linear + BatchNorm + ReLU)
and max-pools over the neighbours. Feature propagation (FP) interpolates a coarse level's
features onto the level below with 3-NN inverse-distance weights, concatenates that level's
own (skip) features and runs another shared MLP, back up to every input point. All neighbour
indices come precomputed in a :class:`~moransac_core.model.ops.Hierarchy`.

Two rewrites keep the work down without changing the function (up to rounding):

* The first layer of a shared MLP is linear, so ``W [x_j - c, f_j] = W_x (x_j - c) + W_f f_j``:
  when the layer is no wider than its input, the SA layer projects each point's features
  once and gathers the projections, instead of projecting every (centroid, neighbour) pair.
* Likewise FP projects the coarse features before interpolating them (``M`` rows rather
  than ``N``) and adds the projected skip features.
"""

from __future__ import annotations

from typing import cast

import torch
from torch import nn

from moransac_core.model.config import DPCConfig
from moransac_core.model.ops import Hierarchy

__all__ = [
    'FeaturePropagation', 'PointNet2Backbone', 'SetAbstraction', 'SharedMLP', 'gather_points',
]


def gather_points(values: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """
    Gather rows of ``values`` (B, N, C) at ``index`` (B, ...) int64; returns (B, ..., C).

    One ``index_select`` on the flattened batch (faster on CPU than ``torch.gather`` with an
    expanded index); differentiable with respect to ``values``.
    """
    batch, points, channels = values.shape
    flat = index.reshape(batch, -1)
    if batch > 1:
        flat = flat + torch.arange(batch, device=index.device).unsqueeze(1) * points
    rows = values.reshape(batch * points, channels).index_select(0, flat.reshape(-1))
    return rows.reshape(*index.shape, channels)


class _NormAct(nn.Module):
    """BatchNorm1d then ReLU over the last dimension of a tensor of any rank."""

    def __init__(self, channels: int, momentum: float) -> None:
        super().__init__()
        self.norm: nn.Module = nn.BatchNorm1d(channels, momentum=momentum)
        self.act = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        shape = x.shape
        return cast(torch.Tensor, self.act(self.norm(x.reshape(-1, shape[-1]))).reshape(shape))


class SharedMLP(nn.Module):
    """Linear (no bias) + BatchNorm1d + ReLU per width, applied to the last dimension."""

    def __init__(self, in_channels: int, widths: tuple[int, ...], momentum: float) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        for width in widths:
            layers += [nn.Linear(in_channels, width, bias=False), _NormAct(width, momentum)]
            in_channels = width
        self.layers = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return cast(torch.Tensor, self.layers(x))


class SetAbstraction(nn.Module):
    """
    One SA level: group, shared MLP on ``[x_j - c, f_j]``, max-pool over the neighbours.

    Parameters
    ----------
    feature_channels : Channels of the previous level's features (without xyz).
    widths : Widths of the shared MLP.
    momentum : BatchNorm momentum.

    """

    def __init__(self, feature_channels: int, widths: tuple[int, ...], momentum: float) -> None:
        super().__init__()
        in_channels = 3 + feature_channels
        self.first = nn.Linear(in_channels, widths[0], bias=False)
        self.first_norm = _NormAct(widths[0], momentum)
        self.rest = SharedMLP(widths[0], widths[1:], momentum)
        self.project_first = widths[0] <= in_channels
        self.out_channels = widths[-1]

    def forward(self, xyz: torch.Tensor, features: torch.Tensor, sample_index: torch.Tensor,
                group_index: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """
        Abstract ``xyz`` (B, N, 3) with ``features`` (B, N, C) onto the sampled centroids.

        Returns the centroids (B, M, 3) and their features (B, M, C_out).
        """
        centres = gather_points(xyz, sample_index)  # (B, M, 3)
        relative = gather_points(xyz, group_index) - centres.unsqueeze(2)  # (B, M, S, 3)
        if self.project_first:
            # Only the features are projected before gathering; the coordinates enter as exact
            # offsets, so nothing cancels (which would cost precision under bf16 autocast).
            weight_xyz, weight_features = self.first.weight[:, :3], self.first.weight[:, 3:]
            projected = nn.functional.linear(features, weight_features)  # (B, N, W0)
            # A folded BatchNorm's shift (model/fold.py) rides on the coordinate part.
            grouped = (gather_points(projected, group_index)
                       + nn.functional.linear(relative, weight_xyz, self.first.bias))
        else:
            grouped = torch.cat([relative, gather_points(features, group_index)], dim=-1)
            grouped = self.first(grouped)  # (B, M, S, W0)
        grouped = self.rest(self.first_norm(grouped))  # (B, M, S, C_out)
        return centres, grouped.amax(dim=2)


class FeaturePropagation(nn.Module):
    """
    One FP level: 3-NN interpolation of coarse features, skip concatenation, shared MLP.

    Parameters
    ----------
    coarse_channels : Channels of the coarse level's features.
    skip_channels : Channels of the fine level's own features.
    widths : Widths of the shared MLP.
    momentum : BatchNorm momentum.

    """

    def __init__(self, coarse_channels: int, skip_channels: int, widths: tuple[int, ...],
                 momentum: float) -> None:
        super().__init__()
        # Together these two are one Linear on [interpolated, skip] (see the module docstring).
        self.coarse = nn.Linear(coarse_channels, widths[0], bias=False)
        self.skip = nn.Linear(skip_channels, widths[0], bias=False)
        self.first_norm = _NormAct(widths[0], momentum)
        self.rest = SharedMLP(widths[0], widths[1:], momentum)
        self.out_channels = widths[-1]

    def forward(self, coarse: torch.Tensor, skip: torch.Tensor, interp_index: torch.Tensor,
                interp_weight: torch.Tensor) -> torch.Tensor:
        """
        Propagate ``coarse`` (B, M, C) onto the N fine points with ``skip`` (B, N, C_skip).

        ``interp_index`` and ``interp_weight`` are (B, N, 3). Returns (B, N, C_out).
        """
        neighbours = gather_points(self.coarse(coarse), interp_index)  # (B, N, 3, W0)
        interpolated = (neighbours * interp_weight.unsqueeze(-1)).sum(dim=2)  # (B, N, W0)
        return cast(torch.Tensor, self.rest(self.first_norm(interpolated + self.skip(skip))))


class PointNet2Backbone(nn.Module):
    """
    SA levels down to ``sa_centroids[-1]`` points, FP levels back up to all N input points.

    Input ``features`` (B, N, C) with ``C = config.in_channels``: xyz in network units
    first, then rgb and normal (or normal only). Output (B, N, ``config.feature_dim``).
    """

    def __init__(self, config: DPCConfig) -> None:
        super().__init__()
        self.config = config
        channels = [config.in_channels - 3]  # point features of level 0: rgb + normal
        self.sa = nn.ModuleList()
        for widths in config.sa_mlps:
            self.sa.append(SetAbstraction(channels[-1], widths, config.bn_momentum))
            channels.append(widths[-1])
        self.fp = nn.ModuleList()
        coarse = channels[-1]
        for step, widths in enumerate(config.fp_mlps):
            skip = channels[-2 - step]
            self.fp.append(FeaturePropagation(coarse, skip, widths, config.bn_momentum))
            coarse = widths[-1]

    def forward(self, features: torch.Tensor, hierarchy: Hierarchy) -> torch.Tensor:
        """Return per-point features (B, N, feature_dim) of ``features`` (B, N, C)."""
        xyz = features[..., :3].contiguous()
        levels = [features[..., 3:].contiguous()]
        for level, sa in enumerate(self.sa):
            xyz, level_features = sa(xyz, levels[-1], hierarchy.sample_index[level],
                                     hierarchy.group_index[level])
            levels.append(level_features)
        out = levels[-1]
        last = len(self.sa) - 1
        for step, fp in enumerate(self.fp):
            level = last - step  # interpolate level + 1 onto level (0 = the input points)
            out = fp(out, levels[level], hierarchy.interp_index[level],
                     hierarchy.interp_weight[level])
        return out
