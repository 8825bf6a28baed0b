"""
Every parameter of every baseline, in one place: one frozen dataclass per method.

Units are in the names (``_m`` metres, ``_deg`` degrees). Defaults suit 32768-point tabletop
clouds from a depth camera about 0.5-1.5 m away (point spacing about 3 mm, noise about 2 mm).
Each class checks its values in ``__post_init__`` and raises
:class:`~moransac_core.errors.ConfigError` with the offending field named.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from moransac_core.errors import ConfigError

__all__ = [
    'BaselineConfig',
    'GcRansacConfig',
    'IterativeConfig',
    'MagsacConfig',
    'MagsacPlusPlusConfig',
    'O3dPatchesConfig',
    'OpsConfig',
    'RansacConfig',
    'SearchConfig',
]


def _require(ok: bool, owner: object, name: str, rule: str) -> None:
    if not ok:
        value = getattr(owner, name)
        raise ConfigError(f'{type(owner).__name__}.{name} must be {rule}, got {value!r}')


def _check_types(owner: object) -> None:
    """Reject values of the wrong kind (bool for a number, float for an int, ...)."""
    for f in fields(owner):  # type: ignore[arg-type]
        value = getattr(owner, f.name)
        kind = f.type if isinstance(f.type, str) else getattr(f.type, '__name__', '')
        if kind == 'int':
            _require(isinstance(value, int) and not isinstance(value, bool), owner, f.name,
                     'an int')
        elif kind == 'float':
            _require(isinstance(value, (int, float)) and not isinstance(value, bool)
                     and math.isfinite(value), owner, f.name, 'a finite number')
        elif kind == 'bool':
            _require(isinstance(value, bool), owner, f.name, 'a bool')
        elif kind == 'IterativeConfig':
            _require(isinstance(value, IterativeConfig), owner, f.name, 'an IterativeConfig')
        elif kind == 'SearchConfig':
            _require(isinstance(value, SearchConfig), owner, f.name, 'a SearchConfig')


@dataclass(frozen=True)
class IterativeConfig:
    """
    The shared multi-plane protocol (see :mod:`moransac_core.baselines.iterative`).

    Attributes
    ----------
    component_radius_m : Inliers closer than this are linked when the inliers of one fit are
        split into connected components (one plane instance per large component).
    min_plane_points : A component needs at least this many points to become a plane; the
        fit as a whole needs as many inliers to count as a success.
    component_max_angle_deg : A component whose own least-squares plane is tilted more than
        this from the fitted plane is a cross-section of another surface (the threshold band
        of a plane cutting through a perpendicular face); it goes back to the pool.
    max_planes : Stop after this many planes.
    max_consecutive_failures : Stop after this many fits in a row that yield no plane.

    """

    component_radius_m: float = 0.015
    min_plane_points: int = 100
    component_max_angle_deg: float = 30.0
    max_planes: int = 40
    max_consecutive_failures: int = 3

    def __post_init__(self) -> None:
        _check_types(self)
        _require(self.component_radius_m > 0, self, 'component_radius_m', '> 0')
        _require(self.min_plane_points >= 3, self, 'min_plane_points', '>= 3')
        _require(0 < self.component_max_angle_deg <= 90, self, 'component_max_angle_deg',
                 'in (0, 90]')
        _require(self.max_planes >= 1, self, 'max_planes', '>= 1')
        _require(self.max_consecutive_failures >= 1, self, 'max_consecutive_failures', '>= 1')


@dataclass(frozen=True)
class SearchConfig:
    """
    The hypothesise-and-verify loop shared by GC-RANSAC, MAGSAC and MAGSAC++.

    Attributes
    ----------
    confidence : Stop once an all-inlier minimal sample has been drawn with this probability
        (the usual adaptive bound from the best model's inlier ratio).
    min_iterations : Draw at least this many minimal samples.
    max_iterations : Draw at most this many minimal samples per fitted plane.
    batch_size : Hypotheses drawn and scored together (one matrix product per batch).
    score_points : Hypotheses are scored on a fixed random subset of at most this many points;
        the model kept is then verified on all of them.
    prescreen_points : Preemptive verification: every hypothesis is first scored by its
        inlier count on a random subset of this many of the scoring points ...
    prescreen_fraction : ... and only this fraction of each batch, the best by that count,
        is scored by the method's own quality function.

    """

    confidence: float = 0.99
    min_iterations: int = 50
    max_iterations: int = 1000
    batch_size: int = 100
    score_points: int = 4096
    prescreen_points: int = 512
    prescreen_fraction: float = 0.1

    def __post_init__(self) -> None:
        _check_types(self)
        _require(0 < self.confidence < 1, self, 'confidence', 'in (0, 1)')
        _require(self.min_iterations >= 1, self, 'min_iterations', '>= 1')
        _require(self.max_iterations >= self.min_iterations, self, 'max_iterations',
                 '>= min_iterations')
        _require(self.batch_size >= 1, self, 'batch_size', '>= 1')
        _require(self.score_points >= 3, self, 'score_points', '>= 3')
        _require(self.prescreen_points >= 3, self, 'prescreen_points', '>= 3')
        _require(0 < self.prescreen_fraction <= 1, self, 'prescreen_fraction', 'in (0, 1]')


@dataclass(frozen=True)
class RansacConfig:
    """
    Iterative Open3D RANSAC (``PointCloud.segment_plane``).

    Attributes
    ----------
    distance_threshold_m : Inlier distance to the plane.
    ransac_n : Points per minimal sample (3 for a plane; more gives a least-squares sample).
    num_iterations : Hypotheses per fitted plane.
    probability : Open3D's early-exit confidence. Keep 1 (no early exit): below 1, when
        Open3D stops depends on the timing of its threads, and results vary run to run.
    fit_points : Open3D fits a random subset of at most this many pool points (its cost is
        iterations times points); the inliers are then all pool points within
        ``distance_threshold_m`` of its plane.
    iterative : The multi-plane protocol.

    """

    distance_threshold_m: float = 0.008
    ransac_n: int = 3
    num_iterations: int = 1000
    probability: float = 1.0
    fit_points: int = 2048
    iterative: IterativeConfig = field(default_factory=IterativeConfig)

    def __post_init__(self) -> None:
        _check_types(self)
        _require(self.distance_threshold_m > 0, self, 'distance_threshold_m', '> 0')
        _require(self.ransac_n >= 3, self, 'ransac_n', '>= 3')
        _require(self.num_iterations >= 1, self, 'num_iterations', '>= 1')
        _require(0 < self.probability <= 1, self, 'probability', 'in (0, 1]')
        _require(self.fit_points >= self.ransac_n, self, 'fit_points', '>= ransac_n')


@dataclass(frozen=True)
class GcRansacConfig:
    """
    Graph-Cut RANSAC (Barath and Matas, CVPR 2018).

    Attributes
    ----------
    distance_threshold_m : The threshold ε. As in the reference implementation, scoring,
        labelling and the returned inliers use the truncated threshold ``1.5 ε``.
    spatial_coherence_weight : λ in [0, 1): the graph-cut energy is ``(1 - λ)`` times the
        unary (truncated-quadratic) terms plus ``λ`` times the pairwise terms. 0.14 is the
        value of the reference implementation's example.
    neighbourhood_radius_m : Points closer than this are neighbours in the graph.
    neighbourhood_max_neighbours : At most this many neighbours per point (kNN capped at the
        radius).
    max_graph_cuts : Graph-cut labellings per local optimisation at most (each followed by
        an inner RANSAC); it stops as soon as the score does not improve.
    lo_inner_iterations : Least-squares fits on random subsets per labelling (inner RANSAC).
    lo_sample_size : Points per inner-RANSAC subset (the reference uses 7 times the minimal
        sample size).
    min_iterations_before_lo : Local optimisation starts only after this many samples.
    final_lsq_iterations : Iterations of the final Tukey-weighted least-squares refit.
    search : The sample-and-score loop.
    iterative : The multi-plane protocol.

    """

    distance_threshold_m: float = 0.006
    spatial_coherence_weight: float = 0.14
    neighbourhood_radius_m: float = 0.01
    neighbourhood_max_neighbours: int = 8
    max_graph_cuts: int = 3
    lo_inner_iterations: int = 10
    lo_sample_size: int = 21
    min_iterations_before_lo: int = 50
    final_lsq_iterations: int = 3
    search: SearchConfig = field(default_factory=SearchConfig)
    iterative: IterativeConfig = field(default_factory=IterativeConfig)

    def __post_init__(self) -> None:
        _check_types(self)
        _require(self.distance_threshold_m > 0, self, 'distance_threshold_m', '> 0')
        _require(0 <= self.spatial_coherence_weight < 1, self, 'spatial_coherence_weight',
                 'in [0, 1)')
        _require(self.neighbourhood_radius_m > 0, self, 'neighbourhood_radius_m', '> 0')
        _require(self.neighbourhood_max_neighbours >= 1, self, 'neighbourhood_max_neighbours',
                 '>= 1')
        _require(self.max_graph_cuts >= 1, self, 'max_graph_cuts', '>= 1')
        _require(self.lo_inner_iterations >= 1, self, 'lo_inner_iterations', '>= 1')
        _require(self.lo_sample_size >= 3, self, 'lo_sample_size', '>= 3')
        _require(self.min_iterations_before_lo >= 0, self, 'min_iterations_before_lo', '>= 0')
        _require(self.final_lsq_iterations >= 0, self, 'final_lsq_iterations', '>= 0')


@dataclass(frozen=True)
class MagsacConfig:
    """
    MAGSAC, σ-consensus (Barath, Matas and Noskova, CVPR 2019).

    Attributes
    ----------
    maximum_threshold_m : σ_max as a residual: points farther than this never support a model.
    reference_threshold_m : The reference threshold of the reference implementation: points
        closer than this count as inliers (for the adaptive stopping rule and as the inliers
        handed to the multi-plane protocol).
    partition_number : Number of σ bins of the numerical integration over σ.
    search : The sample-and-score loop.
    iterative : The multi-plane protocol.

    """

    maximum_threshold_m: float = 0.016
    reference_threshold_m: float = 0.008
    partition_number: int = 10
    search: SearchConfig = field(default_factory=SearchConfig)
    iterative: IterativeConfig = field(default_factory=IterativeConfig)

    def __post_init__(self) -> None:
        _check_types(self)
        _require(self.maximum_threshold_m > 0, self, 'maximum_threshold_m', '> 0')
        _require(0 < self.reference_threshold_m <= self.maximum_threshold_m, self,
                 'reference_threshold_m', 'in (0, maximum_threshold_m]')
        _require(self.partition_number >= 1, self, 'partition_number', '>= 1')


@dataclass(frozen=True)
class MagsacPlusPlusConfig:
    """
    MAGSAC++, σ-consensus++ (Barath, Noskova, Ivashechkin and Matas, CVPR 2020).

    Attributes
    ----------
    maximum_threshold_m : The largest residual that can support a model, ``k σ_max``.
    reference_threshold_m : Points closer than this count as inliers (stopping rule, and the
        inliers handed to the multi-plane protocol).
    residual_dof : ν, the degrees of freedom of the χ distribution of residuals: the paper
        takes the dimension of the data points, 3 for 3-D points.
    quantile_probability : ``k`` is the quantile of the χ(ν) distribution at this probability
        (0.99 gives k = 3.37 for ν = 3 and the paper's 3.64 for ν = 4).
    irls_iterations : Iteratively re-weighted least-squares steps of σ-consensus++.
    search : The sample-and-score loop.
    iterative : The multi-plane protocol.

    """

    maximum_threshold_m: float = 0.016
    reference_threshold_m: float = 0.008
    residual_dof: int = 3
    quantile_probability: float = 0.99
    irls_iterations: int = 3
    search: SearchConfig = field(default_factory=SearchConfig)
    iterative: IterativeConfig = field(default_factory=IterativeConfig)

    def __post_init__(self) -> None:
        _check_types(self)
        _require(self.maximum_threshold_m > 0, self, 'maximum_threshold_m', '> 0')
        _require(0 < self.reference_threshold_m <= self.maximum_threshold_m, self,
                 'reference_threshold_m', 'in (0, maximum_threshold_m]')
        _require(2 <= self.residual_dof <= 10, self, 'residual_dof',
                 'in [2, 10] (the weights of ν = 1 diverge at zero residual)')
        _require(0.5 < self.quantile_probability < 1, self, 'quantile_probability',
                 'in (0.5, 1)')
        _require(self.irls_iterations >= 1, self, 'irls_iterations', '>= 1')

    @property
    def sigma_quantile(self) -> float:
        """Return k, the ``quantile_probability`` quantile of χ(ν)."""
        from scipy.stats import chi

        return float(chi.ppf(self.quantile_probability, self.residual_dof))


@dataclass(frozen=True)
class OpsConfig:
    """
    Oriented Point Sampling (Sun and Mordohai, ICRA 2019).

    Attributes
    ----------
    sample_fraction : Fraction of the points that get a normal (local PCA) and may seed a
        one-point hypothesis.
    normal_knn : Neighbours of the local PCA of the sampled points.
    distance_threshold_m : Inlier distance to the plane.
    angle_threshold_deg : Inliers' normals must lie within this angle of the plane normal.
    confidence : Adaptive stopping: enough one-point samples to hit an inlier with this
        probability.
    max_iterations : One-point hypotheses per fitted plane at most.
    merge_angle_deg : Final merge: two planes whose normals differ by less than this ...
    merge_distance_m : ... whose points lie on average within this of the other's plane ...
    merge_adjacency_m : ... and whose point sets come closer than this, become one.
    iterative : The multi-plane protocol.

    """

    sample_fraction: float = 0.02
    normal_knn: int = 20
    distance_threshold_m: float = 0.008
    angle_threshold_deg: float = 20.0
    confidence: float = 0.99
    max_iterations: int = 500
    merge_angle_deg: float = 10.0
    merge_distance_m: float = 0.008
    merge_adjacency_m: float = 0.015
    iterative: IterativeConfig = field(default_factory=IterativeConfig)

    def __post_init__(self) -> None:
        _check_types(self)
        _require(0 < self.sample_fraction <= 1, self, 'sample_fraction', 'in (0, 1]')
        _require(self.normal_knn >= 3, self, 'normal_knn', '>= 3')
        _require(self.distance_threshold_m > 0, self, 'distance_threshold_m', '> 0')
        _require(0 < self.angle_threshold_deg < 90, self, 'angle_threshold_deg', 'in (0, 90)')
        _require(0 < self.confidence < 1, self, 'confidence', 'in (0, 1)')
        _require(self.max_iterations >= 1, self, 'max_iterations', '>= 1')
        _require(0 <= self.merge_angle_deg < 90, self, 'merge_angle_deg', 'in [0, 90)')
        _require(self.merge_distance_m >= 0, self, 'merge_distance_m', '>= 0')
        _require(self.merge_adjacency_m >= 0, self, 'merge_adjacency_m', '>= 0')


@dataclass(frozen=True)
class O3dPatchesConfig:
    """
    Open3D ``PointCloud.detect_planar_patches`` (Araújo and Oliveira, 2020).

    The first five fields are passed to Open3D unchanged (``min_plane_edge_length_m`` as
    ``min_plane_edge_length``; 0 lets Open3D pick 1 % of the cloud's largest dimension, and
    ``min_num_points`` 0 lets it pick 0.1 % of the points).

    Attributes
    ----------
    normal_variance_threshold_deg : Largest spread of normals within a patch.
    coplanarity_deg : Smallest angle-based coplanarity score of a patch.
    outlier_ratio : Largest fraction of outliers of a patch.
    min_plane_edge_length_m : Shortest long edge of a patch.
    min_num_points : Fewest points Open3D fits a patch to.
    search_knn : Neighbours of Open3D's neighbourhood search.
    refine_band_m : Each patch plane is refitted to the points of its box inflated across the
        plane by this much (Open3D's median-based plane can sit this far off its points) ...
    normal_agreement_deg : ... whose normals lie within this angle of the patch normal.
    distance_threshold_m : Inlier distance of the refit, and a point joins the nearest
        refined patch plane within this distance whose box holds it.
    box_margin_m : In-plane growth of each patch box for the refit and the assignment.
    min_plane_points : Patches left with fewer points are dropped (points unassigned).

    """

    normal_variance_threshold_deg: float = 30.0
    coplanarity_deg: float = 75.0
    outlier_ratio: float = 0.75
    min_plane_edge_length_m: float = 0.0
    min_num_points: int = 0
    search_knn: int = 30
    refine_band_m: float = 0.03
    normal_agreement_deg: float = 30.0
    distance_threshold_m: float = 0.008
    box_margin_m: float = 0.005
    min_plane_points: int = 100

    def __post_init__(self) -> None:
        _check_types(self)
        _require(0 < self.normal_variance_threshold_deg < 90, self,
                 'normal_variance_threshold_deg', 'in (0, 90)')
        _require(0 < self.coplanarity_deg < 90, self, 'coplanarity_deg', 'in (0, 90)')
        _require(0 < self.outlier_ratio < 1, self, 'outlier_ratio', 'in (0, 1)')
        _require(self.min_plane_edge_length_m >= 0, self, 'min_plane_edge_length_m', '>= 0')
        _require(self.min_num_points >= 0, self, 'min_num_points', '>= 0')
        _require(self.search_knn >= 3, self, 'search_knn', '>= 3')
        _require(self.refine_band_m >= 0, self, 'refine_band_m', '>= 0')
        _require(0 < self.normal_agreement_deg <= 90, self, 'normal_agreement_deg',
                 'in (0, 90]')
        _require(self.distance_threshold_m > 0, self, 'distance_threshold_m', '> 0')
        _require(self.box_margin_m >= 0, self, 'box_margin_m', '>= 0')
        _require(self.min_plane_points >= 3, self, 'min_plane_points', '>= 3')


BaselineConfig = (RansacConfig | GcRansacConfig | MagsacConfig | MagsacPlusPlusConfig
                  | OpsConfig | O3dPatchesConfig)
"""Any one method's configuration."""
