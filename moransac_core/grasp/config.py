"""Settings of suction target selection: the strategy, the cup and the scoring weights."""

from __future__ import annotations

from dataclasses import dataclass

from moransac_core.config_checks import check_limits, fail, limited

__all__ = ['STRATEGIES', 'GraspConfig']

STRATEGIES = ('highest_centroid', 'seal_aware')
"""``highest_centroid``: the paper's rule; ``seal_aware``: where a cup of the configured radius
seals best, still preferring the top of the pile."""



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

    strategy: str = limited('highest_centroid', choices=STRATEGIES)
    cup_radius_m: float = limited(0.015, low=0.0, high=0.5, low_open=True)
    min_cluster_points: int = limited(200, low=3, high=10_000_000, integer=True)
    max_tilt_deg: float = limited(30.0, low=0.0, high=90.0)
    min_height_m: float = limited(0.01, low=0.0, high=10.0)
    max_plane_rms_m: float = limited(0.004, low=0.0, low_open=True)
    over_table_only: bool = True
    edge_margin_m: float = limited(0.003, low=0.0)
    max_footprint_rms_m: float = limited(0.0025, low=0.0, low_open=True)
    max_rim_step_m: float = limited(0.003, low=0.0, low_open=True)
    height_scale_m: float = limited(0.05, low=0.0, low_open=True)
    height_weight: float = limited(1.0, low=0.0)
    edge_weight: float = limited(0.5, low=0.0)
    flatness_weight: float = limited(0.25, low=0.0)
    angle_weight: float = limited(0.25, low=0.0)
    max_candidates_per_cluster: int = limited(8, low=1, high=1000, integer=True)

    def __post_init__(self) -> None:
        if not isinstance(self.over_table_only, bool):
            fail(self, 'over_table_only', 'true or false')
        check_limits(self)
