"""Settings of suction target selection: the strategy, the cup and the scoring weights."""

from __future__ import annotations

from dataclasses import dataclass

from moransac_core.config_checks import fail, is_int, is_number

__all__ = ['STRATEGIES', 'GraspConfig']

STRATEGIES = ('highest_centroid', 'seal_aware')
"""``highest_centroid``: the paper's rule; ``seal_aware``: where a cup of the configured radius
seals best, still preferring the top of the pile."""

_POSITIVE = ('cup_radius_m', 'max_plane_rms_m', 'max_footprint_rms_m', 'max_rim_step_m',
             'height_scale_m')
_NON_NEGATIVE = ('min_height_m', 'edge_margin_m', 'height_weight', 'edge_weight',
                 'flatness_weight', 'angle_weight')


@dataclass(frozen=True)
class GraspConfig:
    """
    How a suction target is chosen among plane clusters (camera frame, metres).

    Attributes
    ----------
    strategy : one of ``STRATEGIES``.
    cup_radius_m : radius of the suction cup's rim.
    min_cluster_points : candidates (and the table) need at least this many points.
    max_tilt_deg : a candidate's normal is at most this far from the table's normal.
    min_height_m : a candidate lies at least this far above the table plane.
    max_plane_rms_m : clusters whose points lie farther (RMS) from their plane are not planar.
    over_table_only : a candidate's point must lie over the table: inside the convex hull of
        the table cluster's points projected onto the table plane (not the chair beside it).
    edge_margin_m : seal_aware: the rim stays at least this far inside the cluster's edge.
    max_footprint_rms_m : seal_aware: RMS of the points under the cup about their plane.
    max_rim_step_m : seal_aware: the rim's sectors (median height of each twelfth of the
        outer ring under the cup, about that plane) may differ by at most this: a step, a
        seam or curvature beyond a bellows cup's compliance breaks the seal.
    height_scale_m, height_weight : seal_aware score term ``height / scale * weight``.
    edge_weight : score term for the rim's clearance from the edge, 0 at the margin, full at
        one more cup radius.
    flatness_weight : score term ``1 - footprint_rms / max_footprint_rms_m``.
    angle_weight : score term ``cos`` of the angle between the approach and the table normal.
    max_candidates_per_cluster : seal_aware: cup spots tried on one cluster, at least a cup
        radius apart.

    """

    strategy: str = 'highest_centroid'
    cup_radius_m: float = 0.015
    min_cluster_points: int = 200
    max_tilt_deg: float = 30.0
    min_height_m: float = 0.01
    max_plane_rms_m: float = 0.004
    over_table_only: bool = True
    edge_margin_m: float = 0.003
    max_footprint_rms_m: float = 0.0025
    max_rim_step_m: float = 0.003
    height_scale_m: float = 0.05
    height_weight: float = 1.0
    edge_weight: float = 0.5
    flatness_weight: float = 0.25
    angle_weight: float = 0.25
    max_candidates_per_cluster: int = 8

    def __post_init__(self) -> None:
        if not isinstance(self.over_table_only, bool):
            fail(self, 'over_table_only', 'true or false')
        if self.strategy not in STRATEGIES:
            fail(self, 'strategy', f'one of {", ".join(STRATEGIES)}')
        if not (is_int(self.min_cluster_points) and self.min_cluster_points >= 3):
            fail(self, 'min_cluster_points', 'an int >= 3')
        if not (is_int(self.max_candidates_per_cluster) and self.max_candidates_per_cluster >= 1):
            fail(self, 'max_candidates_per_cluster', 'an int >= 1')
        if not (is_number(self.max_tilt_deg) and 0 <= self.max_tilt_deg <= 90):
            fail(self, 'max_tilt_deg', 'a number in [0, 90]')
        for name in _POSITIVE:
            if not (is_number(getattr(self, name)) and getattr(self, name) > 0):
                fail(self, name, 'a finite number > 0')
        for name in _NON_NEGATIVE:
            if not (is_number(getattr(self, name)) and getattr(self, name) >= 0):
                fail(self, name, 'a finite number >= 0')
