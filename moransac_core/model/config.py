"""
Every hyperparameter of the Deep Plane Clustering (DPC) network, in one frozen dataclass.

Network units
-------------
The network never sees metres. A cloud is centred on its centroid and divided by
``coord_unit_m`` (default 0.1 m, so one network unit is 10 cm)::

    x_net = (xyz_m - xyz_m.mean(axis=0)) / coord_unit_m

(:func:`moransac_core.model.network.to_network_units`). The neighbour hierarchy, the votes
Δx, the voted points ``p = x_net + Δx`` and the cluster assignment of eq. 1 are all in these
units, and so is the margin of the contrastive loss: the paper's α = 3 is 3 units, which is
``3 * coord_unit_m`` = 0.3 m at the default (a loss module should take α in units and may
report ``alpha * coord_unit_m`` in metres). Colours stay in [0, 1] and normals are unit
vectors. The backbone only uses xyz as offsets from a group centre, so it is translation
invariant: the centring keeps the numbers small, the scale fixes what one unit of vote means.

The defaults suit 32768-point tabletop clouds (about 1 m across, points about 5 mm apart) on a
small CPU: four set-abstraction levels of 2048, 512, 128 and 32 centroids, each grouping its 32
nearest neighbours, and a 128-d feature per input point.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from itertools import pairwise
from typing import Any

from moransac_core.config_checks import fail as _fail
from moransac_core.config_checks import is_int as _is_int
from moransac_core.config_checks import is_number as _is_number
from moransac_core.errors import ConfigError

__all__ = ['ACTIVATIONS', 'GROUPINGS', 'DPCConfig']

ACTIVATIONS = ('relu', 'leaky_relu', 'tanh', 'gelu', 'identity')
"""Non-linearities the voting layers accept."""

GROUPINGS = ('knn', 'ball')
"""``knn``: the S nearest points; ``ball``: the S nearest within a radius, padded with the
nearest (the centroid itself), as PointNet++ pads its ball query with the first neighbour."""


def _as_tuple(value: object, depth: int) -> object:
    """Turn lists (from YAML, JSON or a checkpoint) into tuples, ``depth`` levels deep."""
    if isinstance(value, (list, tuple)):
        return tuple(_as_tuple(v, depth - 1) if depth > 1 else v for v in value)
    return value


@dataclass(frozen=True)
class DPCConfig:
    """
    The DPC network: PointNet++ SSG backbone, feature propagation and voting layers.

    Attributes
    ----------
    use_rgb : Input per point is ``[xyz, rgb, normal]`` (9 channels, RGB-D) if true, else
        ``[xyz, normal]`` (6 channels, depth only); see :attr:`in_channels`.
    coord_unit_m : Length of one network unit in metres (see the module docstring).
    sa_centroids : Centroids per set-abstraction level, chosen by farthest point sampling
        from the previous level's points; strictly decreasing. The first must not exceed the
        number of input points.
    sa_neighbours : Points grouped around each centroid, per level.
    grouping : ``'knn'`` or ``'ball'`` (see :data:`GROUPINGS`).
    sa_radius_units : Ball radius per level in network units; used only with
        ``grouping='ball'``.
    sa_mlps : Widths of each level's shared MLP (Linear + BatchNorm + ReLU per width); the
        input of level l is the 3 relative coordinates plus level l-1's features.
    fp_mlps : Widths of each feature-propagation MLP, coarsest first: entry 0 interpolates
        the last level onto the one before it, the last entry onto the input points. Its
        input is the interpolated features concatenated with the finer level's own features
        (for the input points: rgb and normal, or normal only).
    feature_dim : Feature per input point; must equal the last width of ``fp_mlps``.
    vote_hidden : Width of the first voting layer.
    vote_activation : Non-linearity after the first voting layer.
    vote_output_activation : Non-linearity after the second (3-wide) voting layer, which is
        then followed by BatchNorm1d, as the paper orders them.
    bn_momentum : Momentum of every BatchNorm's running statistics (PyTorch convention).
    vote_init_scale : Initial weight (gamma) of the votes' BatchNorm: the initial votes have
        about this spread (network units) around a common offset, so an untrained network
        starts from the clusters of plain FPS (eq. 1 with near-zero votes) instead of from
        random votes about one unit (0.1 m) wide, which scramble the clusters; training then
        grows the votes where they make clusters purer. 1.0: PyTorch's default.

    """

    use_rgb: bool = True
    coord_unit_m: float = 0.1
    sa_centroids: tuple[int, ...] = (2048, 512, 128, 32)
    sa_neighbours: tuple[int, ...] = (32, 32, 32, 32)
    grouping: str = 'knn'
    sa_radius_units: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0)
    sa_mlps: tuple[tuple[int, ...], ...] = (
        (64, 64, 128), (128, 128, 256), (128, 128, 256), (128, 128, 256))
    fp_mlps: tuple[tuple[int, ...], ...] = ((256, 256), (256, 256), (256, 128), (128, 128))
    feature_dim: int = 128
    vote_hidden: int = 128
    vote_activation: str = 'relu'
    vote_output_activation: str = 'relu'
    bn_momentum: float = 0.1
    vote_init_scale: float = 0.01

    def __post_init__(self) -> None:
        for name, depth in (('sa_centroids', 1), ('sa_neighbours', 1), ('sa_radius_units', 1),
                            ('sa_mlps', 2), ('fp_mlps', 2)):
            object.__setattr__(self, name, _as_tuple(getattr(self, name), depth))
        self._check_scalars()
        self._check_levels()

    def _check_scalars(self) -> None:
        if not isinstance(self.use_rgb, bool):
            _fail(self, 'use_rgb', 'a bool')
        if not (_is_number(self.coord_unit_m) and self.coord_unit_m > 0):
            _fail(self, 'coord_unit_m', 'a number > 0')
        if self.grouping not in GROUPINGS:
            _fail(self, 'grouping', f'one of {GROUPINGS}')
        for name in ('feature_dim', 'vote_hidden'):
            if not (_is_int(getattr(self, name)) and getattr(self, name) >= 1):
                _fail(self, name, 'an int >= 1')
        for name in ('vote_activation', 'vote_output_activation'):
            if getattr(self, name) not in ACTIVATIONS:
                _fail(self, name, f'one of {ACTIVATIONS}')
        if not (_is_number(self.bn_momentum) and 0 < self.bn_momentum <= 1):
            _fail(self, 'bn_momentum', 'a number in (0, 1]')
        if not (_is_number(self.vote_init_scale) and self.vote_init_scale > 0):
            _fail(self, 'vote_init_scale', 'a number > 0')

    def _check_levels(self) -> None:
        levels = self.sa_centroids
        if not (isinstance(levels, tuple) and levels and all(_is_int(m) for m in levels)):
            _fail(self, 'sa_centroids', 'a non-empty tuple of ints')
        if levels[-1] < 3 or any(a <= b for a, b in pairwise(levels)):
            _fail(self, 'sa_centroids', 'strictly decreasing with the last >= 3 (3-NN '
                  'interpolation needs 3 coarse points)')
        count = len(levels)
        for name in ('sa_neighbours', 'sa_radius_units', 'sa_mlps', 'fp_mlps'):
            value = getattr(self, name)
            if not (isinstance(value, tuple) and len(value) == count):
                _fail(self, name, f'a tuple with one entry per level ({count})')
        for level, s in enumerate(self.sa_neighbours):
            if not (_is_int(s) and s >= 1):
                _fail(self, 'sa_neighbours', 'ints >= 1')
            if level > 0 and s > levels[level - 1]:
                _fail(self, 'sa_neighbours', f"at most the previous level's centroids at level "
                      f'{level} ({levels[level - 1]})')
        if not all(_is_number(r) and r > 0 for r in self.sa_radius_units):
            _fail(self, 'sa_radius_units', 'numbers > 0')
        for name in ('sa_mlps', 'fp_mlps'):
            for widths in getattr(self, name):
                if not (isinstance(widths, tuple) and widths
                        and all(_is_int(w) and w >= 1 for w in widths)):
                    _fail(self, name, 'non-empty tuples of ints >= 1')
        if self.fp_mlps[-1][-1] != self.feature_dim:
            raise ConfigError(f'DPCConfig.fp_mlps must end in feature_dim={self.feature_dim}, '
                              f'got {self.fp_mlps[-1][-1]}')

    @property
    def in_channels(self) -> int:
        """Channels per input point: 9 (xyz, rgb, normal) or 6 (xyz, normal)."""
        return 9 if self.use_rgb else 6

    @property
    def num_levels(self) -> int:
        """Number of set-abstraction (and feature-propagation) levels."""
        return len(self.sa_centroids)

    @property
    def min_points(self) -> int:
        """Fewest input points the network accepts: the first level's centroids."""
        return self.sa_centroids[0]

    def to_dict(self) -> dict[str, Any]:
        """Return the config as a dict of plain values (tuples become lists)."""

        def plain(value: object) -> object:
            return [plain(v) for v in value] if isinstance(value, tuple) else value

        return {key: plain(value) for key, value in asdict(self).items()}

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> DPCConfig:
        """
        Build a config from :meth:`to_dict` output (or YAML); unknown keys are an error.

        Missing keys take their defaults.
        """
        if not isinstance(values, dict):
            raise ConfigError(f'DPCConfig.from_dict needs a dict, got {type(values).__name__}')
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ConfigError(f'DPCConfig has no field(s) {", ".join(map(str, unknown))}')
        return cls(**values)
