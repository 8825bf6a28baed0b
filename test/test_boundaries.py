"""Boundary evidence before a merge, each rule with the scene that needs it (issue 12)."""

from __future__ import annotations

import numpy as np
import pytest

from moransac_core.errors import ConfigError
from moransac_core.geometry.cloud import rgbd_to_cloud
from moransac_core.inference import MORansacConfig, MORansacSegmenter
from moransac_core.inference.boundaries import (
    BoundaryConfig,
    BoundaryEvidence,
    DepthSeams,
    cluster_noise,
    rgb_to_lab,
    split_at_seams,
)
from moransac_core.inference.merge import MergeConfig, merge_clusters, merge_clusters_naive

TABLE_M = 0.8
TOP_M = 0.7
F_PX = 600.0


def scene(boxes: list[tuple], height: int = 120, width: int = 200,
          table_rgb: tuple[int, int, int] = (120, 110, 100), table_m: float = TABLE_M,
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """
    A camera looking straight down at a table ``table_m`` (0.8 m) away; each box
    ``(v0, v1, u0, u1, rgb)``
    a top 0.7 m away (or ``(v0, v1, u0, u1, rgb, depth_m)``) over rows v0:v1, columns u0:u1.
    Returns rgb, depth, K and the (H, W) label image (0 table, i + 1 box i's top).
    """
    K = np.array([[F_PX, 0, width / 2], [0, F_PX, height / 2], [0, 0, 1]])
    depth = np.full((height, width), table_m, np.float32)
    rgb = np.zeros((height, width, 3), np.uint8)
    rgb[:] = table_rgb
    label = np.zeros((height, width), np.int64)
    for i, (v0, v1, u0, u1, colour, *top) in enumerate(boxes):
        depth[v0:v1, u0:u1] = top[0] if top else TOP_M
        rgb[v0:v1, u0:u1] = colour
        label[v0:v1, u0:u1] = i + 1
    return rgb, depth, K, label


def top_plane() -> np.ndarray:
    return np.array([0.0, 0.0, -1.0, TOP_M])  # n . x + d = 0, normal facing the camera


def table_plane() -> np.ndarray:
    return np.array([0.0, 0.0, -1.0, TABLE_M])


def evidence(rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, cluster_image: np.ndarray,
             planes: np.ndarray, config: BoundaryConfig | None = None,
             ) -> tuple[BoundaryEvidence, np.ndarray, np.ndarray]:
    """The evidence on the full-resolution cloud; clusters = ``cluster_image`` - 1."""
    cloud = rgbd_to_cloud(rgb, depth, K, normals_knn=8)
    labels = cluster_image.reshape(-1)[cloud.pixel_index] - 1
    return (BoundaryEvidence(cloud.xyz, cloud.rgb, cloud.pixel_index, labels, planes,
                             depth, K, config), cloud.xyz, labels)


def test_lab_of_reference_colours() -> None:
    lab = rgb_to_lab(np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0],
                               [0.0, 0.0, 1.0]]))
    assert lab[0] == pytest.approx([100.0, 0.0, 0.0], abs=0.05)
    assert lab[1] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)
    assert lab[2] == pytest.approx([53.24, 80.09, 67.20], abs=0.05)  # sRGB red, D65
    assert lab[3] == pytest.approx([32.30, 79.19, -107.86], abs=0.05)


def test_a_gap_between_two_equal_height_tops_is_free_space() -> None:
    # Two same-coloured tops 8 px (about 9 mm at 0.7 m) apart: the table shows between them.
    rgb, depth, K, image = scene([(30, 90, 40, 96, (200, 40, 40)),
                                  (30, 90, 104, 160, (200, 40, 40))])
    clusters = np.where(image > 0, image, 0)  # boxes only: 1, 2 -> clusters 0, 1
    planes = np.stack([top_plane(), top_plane()])
    ev, xyz, labels = evidence(rgb, depth, K, clusters, planes)
    assert ev.separated(np.array([0]), np.array([1]))
    assert ev.separated(np.array([1]), np.array([0]))
    config = MergeConfig()
    assert merge_clusters(xyz, labels, planes, config).num_groups == 1  # geometry alone
    fast = merge_clusters(xyz, labels, planes, config, veto=ev.separated)
    naive = merge_clusters_naive(xyz, labels, planes, config, veto=ev.separated)
    assert fast.num_groups == 2
    assert np.array_equal(fast.group, naive.group)


def test_one_top_cut_in_two_sub_clusters_is_no_boundary() -> None:
    rgb, depth, K, image = scene([(30, 90, 40, 160, (200, 40, 40))])
    halves = np.where(image > 0, 1 + (np.arange(image.shape[1]) >= 100)[None, :], 0)
    ev, _, _ = evidence(rgb, depth, K, halves, np.stack([top_plane(), top_plane()]))
    assert not ev.separated(np.array([0]), np.array([1]))


def test_a_table_cut_by_an_object_in_front_is_no_boundary() -> None:
    # The box between the two table pieces (each about 0.2 x 0.2 m, a support surface) is in
    # front of the table's plane: an occluder, not free space; the pieces are 5 cm apart.
    rgb, depth, K, image = scene([(0, 160, 160, 200, (40, 60, 200))], height=160, width=360)
    pieces = np.where(image == 0, 1 + (np.arange(360) >= 180)[None, :], 0)
    ev, xyz, labels = evidence(rgb, depth, K, pieces, np.stack([table_plane(), table_plane()]))
    assert not ev.separated(np.array([0]), np.array([1]))
    assert merge_clusters(xyz, labels, np.stack([table_plane(), table_plane()]),
                          veto=ev.separated).num_groups == 1


def test_a_table_cut_in_three_by_objects_is_one_surface_in_mo_ransac() -> None:
    # Two boxes lying across the table, floor to ceiling of the image, cut it into three
    # pieces; the pieces are 0.05 m apart, beyond adjacency, but a support surface merges
    # over beta.
    rgb, depth, K, image = scene([(0, 160, 110, 150, (40, 60, 200)),
                                  (0, 160, 250, 290, (200, 200, 60))], height=160, width=400)
    cloud = rgbd_to_cloud(rgb, depth, K, normals_knn=20, num_points=16000,
                          rng=np.random.default_rng(0))
    segmenter = MORansacSegmenter(MORansacConfig(variant='fps-postprocess'))
    labels = segmenter.segment(cloud).labels
    table = image.reshape(-1)[cloud.pixel_index] == 0
    u = cloud.pixel_index % 400
    majority = [np.bincount(labels[table & piece]).argmax()
                for piece in (u < 110, (u >= 150) & (u < 250), u >= 290)]
    assert majority[0] == majority[1] == majority[2] != 0
    assert np.mean(labels[table] == majority[0]) > 0.95


def test_equal_height_tops_with_a_taller_object_between_stay_apart() -> None:
    # Free space cannot see past the taller box between the two small tops (its pixels are
    # in front of their plane); the tops are 7 cm apart, neither a support surface.
    rgb, depth, K, image = scene([(40, 80, 30, 70, (200, 40, 40)),
                                  (30, 90, 70, 130, (90, 90, 90), 0.6),
                                  (40, 80, 130, 170, (200, 40, 40))])
    clusters = np.where(image == 1, 1, np.where(image == 3, 2, 0))
    planes = np.stack([top_plane(), top_plane()])
    near, xyz, labels = evidence(rgb, depth, K, clusters, planes,
                                 BoundaryConfig(adjacency=False))
    assert not near.separated(np.array([0]), np.array([1]))
    ev, _, _ = evidence(rgb, depth, K, clusters, planes)
    assert ev.separated(np.array([0]), np.array([1]))
    assert merge_clusters(xyz, labels, planes, veto=ev.separated).num_groups == 2


def seam_scene(leak_every: int = 7) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """
    Two same-coloured tops of one height 1 mm apart, as a depth camera sees the gap: one
    pixel column of holes or of the boxes' sides just below the tops (5-9 mm deeper), and
    every ``leak_every``-th row a gap pixel that measured the tops' own depth.
    """
    rgb, depth, K, image = scene([(30, 90, 40, 100, (200, 40, 40)),
                                  (30, 90, 101, 160, (200, 40, 40))])
    rng = np.random.default_rng(3)
    rows = np.arange(30, 90)
    column = np.where(rng.random(len(rows)) < 0.5, 0.0, TOP_M + rng.uniform(0.005, 0.009,
                                                                             len(rows)))
    column[::leak_every] = TOP_M
    depth[rows, 100] = column
    image[rows, 100] = 0
    rgb[rows, 100] = (200, 40, 40)
    return rgb, depth, K, image


def test_same_colour_boxes_1mm_apart_are_cut_at_the_seam() -> None:
    rgb, depth, K, image = seam_scene()
    cloud = rgbd_to_cloud(rgb, depth, K, normals_knn=8)
    box = image.reshape(-1)[cloud.pixel_index]
    # One input cluster over both tops (a nearest-seed cell across the seam), as RANSAC
    # passes it: coplanar.
    labels = np.where(box > 0, 0, -1)
    pieces = split_at_seams(cloud.xyz, cloud.pixel_index, labels, top_plane()[None], depth, K)
    sides = []
    for side in (pieces.labels[box == 1], pieces.labels[box == 2]):
        # A point whose every link crosses the seam is left out (a piece under 3 points).
        counts = np.bincount(side + 1)
        assert counts[1:].max() > 0.97 * len(side)
        sides.append(int(np.argmax(counts[1:])))
    assert sides[0] != sides[1]
    assert np.all(pieces.parent == 0)
    # Each piece's own plane (least squares): the tops' plane, to float32 depth.
    assert np.allclose(pieces.planes[sides], np.stack([top_plane(), top_plane()]), atol=1e-6)
    # And the merge does not join them again: the lines across the seam cross its pixels.
    ev = BoundaryEvidence(cloud.xyz, cloud.rgb, cloud.pixel_index, pieces.labels,
                          pieces.planes, depth, K)
    assert ev.separated(np.array([0]), np.array([1]))


def test_same_colour_boxes_1mm_apart_stay_apart_in_mo_ransac() -> None:
    rgb, depth, K, image = seam_scene()
    cloud = rgbd_to_cloud(rgb, depth, K, normals_knn=20, num_points=12000,
                          rng=np.random.default_rng(0))
    box = image.reshape(-1)[cloud.pixel_index]
    tops = {}
    for name, boundary in (('with', BoundaryConfig()),
                           ('without', BoundaryConfig(seam_split=False, free_space=False))):
        labels = MORansacSegmenter(MORansacConfig(variant='fps-postprocess',
                                                  boundary=boundary)).segment(cloud).labels
        tops[name] = [np.bincount(labels[box == i]).argmax() for i in (1, 2)]
    assert tops['without'][0] == tops['without'][1]
    assert tops['with'][0] != tops['with'][1]


def test_holes_inside_a_surface_do_not_cut_it() -> None:
    # One top with speckle holes, a wide stereo shadow beside it and a band at grazing
    # incidence full of holes: none of these is a seam.
    rgb, depth, K, image = scene([(20, 100, 40, 160, (200, 40, 40))])
    rng = np.random.default_rng(5)
    speckle = rng.random(depth.shape) < 0.004
    depth[speckle] = 0.0
    depth[20:100, 160:166] = 0.0  # the shadow: 6 pixels wide
    band = (slice(40, 60), slice(60, 140))  # 40 % holes
    depth[band] = np.where(rng.random((20, 80)) < 0.4, 0.0, depth[band])
    seams = DepthSeams(depth, K)
    assert not seams.thin_hole[20:100, 160:166].any()
    assert not seams.thin_hole[45:55, 65:135].any()  # the band's inside: holes everywhere
    assert seams.thin_hole[speckle & (image > 0)].mean() > 0.5  # speckle is thin ...
    cloud = rgbd_to_cloud(rgb, depth, K, normals_knn=8)
    top = image.reshape(-1)[cloud.pixel_index] > 0
    labels = np.where(top, 0, -1)
    pieces = split_at_seams(cloud.xyz, cloud.pixel_index, labels, top_plane()[None], depth, K)
    # ... but isolated: the top stays (almost all) one piece.
    assert np.bincount(pieces.labels[top] + 1).max() > 0.98 * top.sum()


def test_a_step_at_the_boundary_separates_a_tray_from_the_table() -> None:
    # A tray 6 mm tall on a table 0.6 m away, its colour: within delta (8 mm) of the table's
    # plane, so Algorithm 2 alone merges the two; the step along the tray's rim does not.
    rgb, depth, K, image = scene([(30, 90, 50, 150, (120, 110, 100), 0.6 - 0.006)],
                                 table_m=0.6)
    rng = np.random.default_rng(1)
    depth = (depth + rng.normal(0, 0.0008, depth.shape)).astype(np.float32)
    clusters = np.where(image > 0, 1, 2)
    planes = np.stack([np.array([0.0, 0.0, -1.0, 0.594]), np.array([0.0, 0.0, -1.0, 0.6])])
    ev, xyz, labels = evidence(rgb, depth, K, clusters, planes)
    assert ev.separated(np.array([0]), np.array([1]))
    flat, _, _ = evidence(rgb, depth, K, clusters, planes, BoundaryConfig(step=False))
    assert not flat.separated(np.array([0]), np.array([1]))
    assert merge_clusters(xyz, labels, planes).num_groups == 1
    assert merge_clusters(xyz, labels, planes, veto=ev.separated).num_groups == 2
    # No step inside one noisy surface: two halves of the table.
    halves = np.where(np.arange(200)[None, :].repeat(120, 0) < 100, 1, 2)
    flat_depth = (depth - np.where(image > 0, -0.006, 0.0)).astype(np.float32)
    same, _, _ = evidence(rgb, flat_depth, K, halves, np.stack([planes[1], planes[1]]))
    assert not same.separated(np.array([0]), np.array([1]))


def test_the_seam_split_cuts_a_cluster_up_a_step() -> None:
    # One sub-plane cluster straddling the tray's rim (both levels inside RANSAC's band) is
    # cut along the rim: the links up the 6 mm step exceed the 4.2 mm the camera's noise
    # explains at 0.6 m.
    rgb, depth, K, image = scene([(30, 90, 50, 150, (120, 110, 100), 0.6 - 0.006)],
                                 table_m=0.6)
    rng = np.random.default_rng(1)
    depth = (depth + rng.normal(0, 0.0008, depth.shape)).astype(np.float32)
    cloud = rgbd_to_cloud(rgb, depth, K, normals_knn=8, num_points=4000,
                          rng=np.random.default_rng(0))  # the pipeline's density: 1 in 6
    tray = image.reshape(-1)[cloud.pixel_index] > 0
    v, u = np.divmod(cloud.pixel_index, 200)
    window = (v >= 15) & (v < 55) & (u >= 30) & (u < 80)  # across the tray's corner
    labels = np.where(window, 0, -1)
    pieces = split_at_seams(cloud.xyz, cloud.pixel_index, labels,
                            np.array([[0.0, 0.0, -1.0, 0.597]]), depth, K)
    on_tray = np.bincount(pieces.labels[window & tray] + 1).argmax() - 1
    on_table = np.bincount(pieces.labels[window & ~tray] + 1).argmax() - 1
    assert on_tray >= 0 and on_table >= 0 and on_tray != on_table
    assert np.mean(pieces.labels[window & tray] == on_tray) > 0.9
    assert np.mean(pieces.labels[window & ~tray] == on_table) > 0.9


def test_cluster_noise_is_measured_and_never_below_the_camera() -> None:
    rng = np.random.default_rng(0)
    xyz = np.column_stack([rng.uniform(-0.1, 0.1, (2000, 2)), np.full(2000, 0.7)])
    labels = np.repeat([0, 1], 1000)
    xyz[1000:, 2] += rng.normal(0, 0.004, 1000)  # cluster 1: 4 mm of noise
    planes = np.stack([top_plane(), top_plane()])
    sigma = cluster_noise(xyz, labels, planes)
    floor = BoundaryConfig().noise.sigma_m(0.7)
    assert sigma[0] == pytest.approx(floor)
    assert 0.0036 < sigma[1] < 0.0044  # 1000 samples: the robust spread within 10 %


def test_touching_equal_height_tops_of_different_colours_are_separated_by_colour() -> None:
    # No gap at all: only the colours tell the two boxes apart.
    rgb, depth, K, image = scene([(30, 90, 40, 100, (200, 40, 40)),
                                  (30, 90, 100, 160, (40, 60, 200))])
    planes = np.stack([top_plane(), top_plane()])
    clusters = np.where(image > 0, image, 0)
    free_only, _, _ = evidence(rgb, depth, K, clusters, planes)  # the default: no colour
    assert not free_only.separated(np.array([0]), np.array([1]))
    ev, xyz, labels = evidence(rgb, depth, K, clusters, planes, BoundaryConfig(colour=True))
    assert ev.separated(np.array([0]), np.array([1]))
    assert merge_clusters(xyz, labels, planes, veto=ev.separated).num_groups == 2


def test_a_faint_seam_with_a_colour_edge_separates_touching_boxes() -> None:
    # Touching tops of two colours whose gap a ray hits on one row in six (holes there): too
    # faint for free space alone, but with the colour edge across it, two objects.
    rgb, depth, K, image = scene([(30, 90, 40, 100, (200, 40, 40)),
                                  (30, 90, 100, 160, (40, 60, 200))])
    depth[30:90:6, 100] = 0.0
    clusters = np.where(image > 0, image, 0)
    planes = np.stack([top_plane(), top_plane()])
    ev, xyz, labels = evidence(rgb, depth, K, clusters, planes)
    assert ev.separated(np.array([0]), np.array([1]))
    assert merge_clusters(xyz, labels, planes, veto=ev.separated).num_groups == 2
    geometry_only, _, _ = evidence(rgb, depth, K, clusters, planes,
                                   BoundaryConfig(colour_seam=False))
    assert not geometry_only.separated(np.array([0]), np.array([1]))
    # One colour either side: the same faint seam is not enough.
    rgb[image > 0] = (200, 40, 40)
    same, _, _ = evidence(rgb, depth, K, clusters, planes)
    assert not same.separated(np.array([0]), np.array([1]))


def test_a_printed_face_stays_one_surface_by_default() -> None:
    # One top with four patches of artwork, cut into sub-clusters along the patches: no gap,
    # so the default evidence (free space only) never vetoes. The colour test would, which is
    # why it is off (the lab frames' printed boxes).
    rgb, depth, K, image = scene([(30, 90, 40, 160, (200, 40, 40))])
    patches = np.where(image > 0, 1 + (np.arange(200) // 30 % 4)[None, :], 0)
    palette = np.array([[200, 40, 40], [240, 220, 30], [30, 30, 30], [250, 250, 250]])
    rgb[image > 0] = palette[patches[image > 0] - 1]
    planes = np.stack([top_plane()] * 4)
    ev, xyz, labels = evidence(rgb, depth, K, patches, planes)
    assert merge_clusters(xyz, labels, planes, veto=ev.separated).num_groups == 1
    coloured, _, _ = evidence(rgb, depth, K, patches, planes, BoundaryConfig(colour=True))
    assert coloured.separated(np.array([0]), np.array([1]))


def test_large_groups_are_exempt_from_the_colour_test() -> None:
    # Two halves of a table in different light: over colour_max_points each, so one surface.
    rgb, depth, K, _ = scene([])
    rgb[:, 100:] = (160, 150, 140)
    halves = 1 + (np.arange(200) >= 100)[None, :].repeat(120, axis=0)
    planes = np.stack([table_plane(), table_plane()])
    ev, _, _ = evidence(rgb, depth, K, halves, planes,
                        BoundaryConfig(colour=True, colour_max_points=4000))
    assert not ev.separated(np.array([0]), np.array([1]))
    strict, _, _ = evidence(rgb, depth, K, halves, planes,
                            BoundaryConfig(colour=True, colour_max_points=100_000))
    assert strict.separated(np.array([0]), np.array([1]))


def test_can_caps_at_one_height_8mm_apart_stay_apart_in_mo_ransac() -> None:
    # Two round caps 7 px (8 mm at 0.7 m) apart, same colour, on a table: the segmenter.
    height, width = 120, 200
    K = np.array([[F_PX, 0, width / 2], [0, F_PX, height / 2], [0, 0, 1]])
    v, u = np.mgrid[:height, :width]
    depth = np.full((height, width), TABLE_M, np.float32)
    rgb = np.full((height, width, 3), 120, np.uint8)
    radius = 24
    for centre_u in (width / 2 - radius - 3.5, width / 2 + radius + 3.5):
        cap = (v - height / 2) ** 2 + (u - centre_u) ** 2 <= radius ** 2
        depth[cap], rgb[cap] = TOP_M, (180, 180, 190)
    cloud = rgbd_to_cloud(rgb, depth, K, normals_knn=20, num_points=12000,
                          rng=np.random.default_rng(0))
    caps = {}
    for name, boundary in (('with', BoundaryConfig()),
                           ('without', BoundaryConfig(free_space=False, colour=False))):
        segmenter = MORansacSegmenter(MORansacConfig(variant='fps-postprocess',
                                                     boundary=boundary))
        labels = segmenter.segment(cloud).labels
        on_caps = labels[np.abs(cloud.xyz[:, 2] - TOP_M) < 0.002]
        left = cloud.xyz[np.abs(cloud.xyz[:, 2] - TOP_M) < 0.002, 0] < 0
        caps[name] = (np.bincount(on_caps[left]).argmax(), np.bincount(on_caps[~left]).argmax())
    assert caps['without'][0] == caps['without'][1]  # the merge alone joins them
    assert caps['with'][0] != caps['with'][1]


def test_without_a_depth_image_only_colour_can_veto() -> None:
    rgb, depth, K, image = scene([(30, 90, 40, 96, (200, 40, 40)),
                                  (30, 90, 104, 160, (200, 40, 40))])
    cloud = rgbd_to_cloud(rgb, depth, K, normals_knn=8)
    labels = np.where(image > 0, image, 0).reshape(-1)[cloud.pixel_index] - 1
    ev = BoundaryEvidence(cloud.xyz, cloud.rgb, cloud.pixel_index, labels,
                          np.stack([top_plane(), top_plane()]), None, None,
                          BoundaryConfig(colour=True))
    assert not ev.separated(np.array([0]), np.array([1]))


@pytest.mark.parametrize('changes', [{'free_space_tau_m': 0.0}, {'colour': 'yes'},
                                     {'free_space_pairs': 0}, {'colour_delta_e': float('nan')},
                                     {'free_space_fraction': 1.5}, {'seam_hole_px': -1},
                                     {'seam_split': 1}, {'support_extent_m': -0.1},
                                     {'colour_seam_fraction': 0.5},
                                     {'noise': 0.001}])
def test_bad_boundary_settings_are_refused(changes: dict) -> None:
    with pytest.raises(ConfigError, match=next(iter(changes))):
        BoundaryConfig(**changes)


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_fast_and_naive_merges_agree_under_a_veto(seed: int) -> None:
    # Sub-clusters of a table and two equal-height tops; a veto that depends only on the two
    # sets of input clusters (as the boundary tests do) must give both twins one partition.
    rng = np.random.default_rng(seed)
    rgb, depth, K, image = scene([(20, 60, 30, 90, (200, 40, 40)),
                                  (70, 110, 110, 180, (40, 60, 200))])
    cloud = rgbd_to_cloud(rgb, depth, K, normals_knn=8, num_points=3000, rng=rng)
    surface = image.reshape(-1)[cloud.pixel_index]
    cells = (cloud.xyz[:, 0] // 0.04).astype(int) * 7 + (cloud.xyz[:, 1] // 0.04).astype(int)
    _, labels = np.unique(surface * 1000 + cells, return_inverse=True)
    planes = np.stack([top_plane() if surface[labels == k][0] else table_plane()
                       for k in range(labels.max() + 1)])
    labels[rng.random(len(labels)) < 0.05] = -1
    banned = set(rng.choice(labels.max() + 1, 4, replace=False).tolist())

    def veto(a: np.ndarray, b: np.ndarray) -> bool:
        return bool(banned & set(a.tolist())) != bool(banned & set(b.tolist()))

    fast = merge_clusters(cloud.xyz, labels, planes, veto=veto)
    naive = merge_clusters_naive(cloud.xyz, labels, planes, veto=veto)
    assert np.array_equal(fast.group, naive.group)
    assert fast.num_groups > merge_clusters(cloud.xyz, labels, planes).num_groups


def test_the_edge_test_sees_a_colour_change_at_the_boundary_not_inside_a_print() -> None:
    config = BoundaryConfig(edge=True)
    # Touching tops of two colours: the bands either side of their seam differ.
    rgb, depth, K, image = scene([(30, 90, 40, 100, (200, 40, 40)),
                                  (30, 90, 100, 160, (40, 60, 200))])
    two = np.where(image > 0, image, 0)
    ev, _, _ = evidence(rgb, depth, K, two, np.stack([top_plane(), top_plane()]), config)
    assert ev.separated(np.array([0]), np.array([1]))
    # One printed top (stripes of artwork) cut in two inside a stripe: the same colour lies
    # on both sides of the cut, whatever the two halves' overall colours.
    rgb, depth, K, image = scene([(30, 90, 40, 160, (200, 40, 40))])
    stripes = np.arange(200) // 30 % 4
    palette = np.array([[200, 40, 40], [240, 220, 30], [30, 30, 30], [250, 250, 250]])
    rgb[image > 0] = palette[np.broadcast_to(stripes, image.shape)[image > 0]]
    halves = np.where(image > 0, 1 + (np.arange(200) >= 105)[None, :], 0)
    ev, _, _ = evidence(rgb, depth, K, halves, np.stack([top_plane(), top_plane()]), config)
    assert not ev.separated(np.array([0]), np.array([1]))


# --- the fast paths against their references (issue 13) -------------------------------------


def test_group_medians_are_numpys_median_per_group() -> None:
    from moransac_core.inference.boundaries import group_medians, group_medians_reference

    rng = np.random.default_rng(0)
    groups = rng.integers(0, 40, 3000)
    groups[groups == 7] = 8  # group 7 empty
    values = rng.normal(size=3000)
    for medians in (group_medians(groups, values, 41),
                    group_medians_reference(groups, values, 41)):
        for k in range(41):
            members = values[groups == k]
            if len(members):
                assert medians[k] == np.median(members)  # odd and even sizes alike
            else:
                assert np.isnan(medians[k])


def test_the_compiled_link_list_equals_the_numpy_reference() -> None:
    from scipy.spatial import cKDTree

    from moransac_core.inference.boundaries import _build_unique_links, _unique_links_reference
    from moransac_core.jit import kernel

    unique_links = kernel(_build_unique_links)
    if unique_links is None:
        pytest.skip('numba is not installed (or MORANSAC_NO_JIT is set)')
    rng = np.random.default_rng(5)
    points = rng.random((3000, 3))
    own = rng.integers(0, 4, 3000)
    _, neighbour = cKDTree(points).query(points, k=7)
    rows, cols = unique_links(neighbour.astype(np.int64), own)
    reference = _unique_links_reference(neighbour, own)
    assert np.array_equal(rows, reference[0]) and np.array_equal(cols, reference[1])
    assert (rows < cols).all() and (own[rows] == own[cols]).all()
    assert len(np.unique(rows * 3000 + cols)) == len(rows)  # each link once


def _seam_evidence() -> tuple[BoundaryEvidence, np.ndarray]:
    """The 1 mm seam scene's two tops as clusters 0 and 1, and the table as cluster 2."""
    rgb, depth, K, image = seam_scene()
    cloud = rgbd_to_cloud(rgb, depth, K, normals_knn=8, num_points=6000,
                          rng=np.random.default_rng(1))
    box = image.reshape(-1)[cloud.pixel_index]
    labels = np.where(box > 0, box - 1, 2)  # the seam's side pixels go with the table
    planes = np.stack([top_plane(), top_plane(), table_plane()])
    return (BoundaryEvidence(cloud.xyz, cloud.rgb, cloud.pixel_index, labels, planes, depth, K),
            labels)


def test_batched_gap_walks_equal_the_line_by_line_reference() -> None:
    ev, labels = _seam_evidence()
    rng = np.random.default_rng(2)
    inside = np.flatnonzero(labels >= 0)
    p, q = rng.choice(inside, 400), rng.choice(inside, 400)
    # Pairs across the seam, along it, top to table, and of one point with itself.
    batched = ev._gaps(p, q)
    assert np.array_equal(batched, [ev._gap(int(a), int(b)) for a, b in zip(p, q, strict=True)])
    assert batched.any() and not batched.all()
    assert not ev._gaps(p[:5], p[:5]).any()


@pytest.mark.parametrize('compiled', [True, False])
@pytest.mark.parametrize('every', [1, 3])
@pytest.mark.parametrize(('first', 'second'), [(0, 1), (1, 2), (0, 2)])
def test_closest_pairs_from_the_window_equal_the_full_search(
        first: int, second: int, every: int, compiled: bool,
        monkeypatch: pytest.MonkeyPatch) -> None:
    from scipy.spatial import cKDTree

    from moransac_core.jit import NO_JIT_ENV

    if not compiled:
        monkeypatch.setenv(NO_JIT_ENV, '1')  # the kd-tree on the window's points
    ev, _ = _seam_evidence()
    # Whole groups (some 900 x 900 pairs and more: the kd-tree decides even when compiled)
    # and every third point (the compiled search compares all pairs).
    a, b = ev.members[first][::every], ev.members[second][::every]
    small, large = (a, b) if len(a) <= len(b) else (b, a)
    windowed = ev._pairs_near(small, large)
    assert windowed is not None  # the groups touch: the window decides
    distance, _ = cKDTree(ev.xyz[large]).query(ev.xyz[small], k=1)
    keep = distance <= distance.min() + ev.config.boundary_band_m
    assert windowed.closest == distance.min()
    assert np.array_equal(windowed.own, small[keep])
    assert np.array_equal(windowed.distance, distance[keep])
    # The nearest points themselves, up to exact ties in distance.
    assert np.allclose(np.linalg.norm(ev.xyz[windowed.own] - ev.xyz[windowed.other], axis=1),
                       distance[keep])


def test_the_window_gives_way_to_the_full_search_for_groups_far_apart() -> None:
    ev, _ = _seam_evidence()
    far = ev.members[0][ev.xyz[ev.members[0], 0] < ev.xyz[ev.members[0], 0].min() + 0.005]
    other = ev.members[1][ev.xyz[ev.members[1], 0] > ev.xyz[ev.members[1], 0].max() - 0.005]
    assert ev._pairs_near(far, other) is None  # more than the window apart
    pairs = ev._boundary_pairs(far, other)
    assert pairs.closest > 0.03 and len(pairs.own)


def test_the_compiled_seam_walk_equals_the_numpy_reference() -> None:
    from moransac_core.inference.boundaries import _build_walk, _Links, _walk_links_reference
    from moransac_core.jit import kernel

    walk = kernel(_build_walk)
    if walk is None:
        pytest.skip('numba is not installed (or MORANSAC_NO_JIT is set)')
    _, depth, K, _ = seam_scene()
    seams = DepthSeams(depth, K)
    rng = np.random.default_rng(4)
    m = 5000
    height, width = depth.shape
    # Links anywhere in the image (also off its edges once shifted), every length up to 12,
    # the tops' plane or the table's, the free-space margin 4-12 mm.
    du, dv = rng.integers(-12, 13, m), rng.integers(-12, 13, m)
    links = _Links(rng.integers(0, width, m), rng.integers(0, height, m), du, dv,
                   np.maximum(np.abs(du), np.abs(dv)),
                   np.where(rng.random((m, 1)) < 0.5, top_plane(), table_plane()),
                   rng.uniform(0.004, 0.012, m))
    skip = rng.random(m) < 0.2
    reference = _walk_links_reference(links, seams, K, skip)
    cut = skip.copy()
    walk(seams.depth, seams.thin_hole, K[0, 0], K[1, 1], K[0, 2], K[1, 2], links.u, links.v,
         links.du, links.dv, links.length, links.plane, links.tau, cut)
    assert np.array_equal(cut[~skip], reference[~skip])
    assert reference[~skip].any() and not reference[~skip].all()
