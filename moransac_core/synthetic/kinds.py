"""
What each scene kind looks like: object counts, size ranges, packing and camera distance.

``sparse``  2-5 large boxes (8-30 cm) with the odd can, some stacked, far camera (0.6-0.9 m);
            the table fills most of the view.
``mixed``   5-11 objects of all types and sizes (boxes, cans, bowls, mugs), some stacked or
            leaning, maybe one row of equal-height boxes; camera 0.45-0.9 m.
``dense``   12-28 small objects (2.5-10 cm) packed tight with 0.5-12 mm gaps around 1-2 grids
            of equal-height boxes with 1-4 mm gaps, plus stacks and leaning boxes (30-70
            objects in all); close camera (0.35-0.5 m), so clutter, not table, fills the view.
``rows``    2-4 grids of equal-height boxes side by side with 1-4 mm gaps (coplanar tops, often
            the same colour) plus a few distractors; camera 0.45-0.75 m.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ['KIND_SPECS', 'ROW_GAP_M', 'KindSpec', 'Range']

Range = tuple[float, float]


@dataclass(frozen=True)
class KindSpec:
    """
    Layout ranges of one scene kind; every ``(lo, hi)`` is sampled uniformly.

    ``type_weights`` are the relative chances of box, cylinder, bowl and mug for free
    objects. ``packing`` is ``'random'`` (uniform in the region with a clearance) or
    ``'compact'`` (each object slid towards the clutter centre until it nearly touches).
    """

    n_free_objects: tuple[int, int]
    box_edge_m: Range
    cylinder_radius_m: Range
    cylinder_height_m: Range
    bowl_radius_m: Range
    mug_radius_m: Range
    type_weights: tuple[float, float, float, float]
    row_groups: tuple[int, int]
    row_columns: tuple[int, int]
    row_rows: tuple[int, int]
    row_box_edge_m: Range
    row_height_m: Range
    stack_probability: float
    lean_attempts: tuple[int, int]
    region_half_m: tuple[float, float]
    packing: str
    clearance_m: Range
    camera_distance_m: Range
    focus_jitter_m: float


ROW_GAP_M: Range = (0.001, 0.004)
"""Gap between neighbouring boxes of a row: 1-4 mm, so their tops look like one plane."""

KIND_SPECS: dict[str, KindSpec] = {
    'sparse': KindSpec(
        n_free_objects=(2, 5), box_edge_m=(0.08, 0.30),
        cylinder_radius_m=(0.03, 0.05), cylinder_height_m=(0.08, 0.20),
        bowl_radius_m=(0.07, 0.10), mug_radius_m=(0.035, 0.045),
        type_weights=(0.75, 0.15, 0.05, 0.05),
        row_groups=(0, 0), row_columns=(2, 3), row_rows=(1, 1),
        row_box_edge_m=(0.06, 0.15), row_height_m=(0.05, 0.15),
        stack_probability=0.25, lean_attempts=(0, 1), region_half_m=(0.26, 0.18),
        packing='random', clearance_m=(0.02, 0.08), camera_distance_m=(0.6, 0.9),
        focus_jitter_m=0.06,
    ),
    'mixed': KindSpec(
        n_free_objects=(5, 11), box_edge_m=(0.04, 0.22),
        cylinder_radius_m=(0.025, 0.045), cylinder_height_m=(0.06, 0.18),
        bowl_radius_m=(0.05, 0.09), mug_radius_m=(0.03, 0.042),
        type_weights=(0.55, 0.2, 0.1, 0.15),
        row_groups=(0, 1), row_columns=(2, 4), row_rows=(1, 1),
        row_box_edge_m=(0.04, 0.12), row_height_m=(0.03, 0.12),
        stack_probability=0.3, lean_attempts=(0, 2), region_half_m=(0.22, 0.16),
        packing='random', clearance_m=(0.004, 0.04), camera_distance_m=(0.45, 0.9),
        focus_jitter_m=0.05,
    ),
    'dense': KindSpec(
        n_free_objects=(12, 28), box_edge_m=(0.025, 0.10),
        cylinder_radius_m=(0.015, 0.035), cylinder_height_m=(0.04, 0.12),
        bowl_radius_m=(0.04, 0.065), mug_radius_m=(0.025, 0.035),
        type_weights=(0.65, 0.2, 0.05, 0.1),
        row_groups=(1, 2), row_columns=(3, 6), row_rows=(1, 3),
        row_box_edge_m=(0.025, 0.07), row_height_m=(0.025, 0.08),
        stack_probability=0.35, lean_attempts=(1, 3), region_half_m=(0.17, 0.13),
        packing='compact', clearance_m=(0.0005, 0.012), camera_distance_m=(0.35, 0.5),
        focus_jitter_m=0.03,
    ),
    'rows': KindSpec(
        n_free_objects=(0, 4), box_edge_m=(0.04, 0.15),
        cylinder_radius_m=(0.02, 0.04), cylinder_height_m=(0.05, 0.15),
        bowl_radius_m=(0.05, 0.08), mug_radius_m=(0.03, 0.04),
        type_weights=(0.6, 0.2, 0.1, 0.1),
        row_groups=(2, 4), row_columns=(2, 6), row_rows=(1, 3),
        row_box_edge_m=(0.03, 0.12), row_height_m=(0.03, 0.15),
        stack_probability=0.15, lean_attempts=(0, 1), region_half_m=(0.2, 0.15),
        packing='compact', clearance_m=(0.003, 0.03), camera_distance_m=(0.45, 0.75),
        focus_jitter_m=0.04,
    ),
}
