"""Boundary evidence before a merge: free space on the depth image, colour of small groups."""

from __future__ import annotations

import numpy as np
import pytest

from moransac_core.boundaries import BoundaryConfig, BoundaryEvidence, rgb_to_lab
from moransac_core.errors import ConfigError
from moransac_core.geometry.cloud import rgbd_to_cloud
from moransac_core.inference import MORansacConfig, MORansacSegmenter
from moransac_core.merge import MergeConfig, merge_clusters, merge_clusters_naive

TABLE_M = 0.8
TOP_M = 0.7
F_PX = 600.0


def scene(boxes: list[tuple[int, int, int, int, tuple[int, int, int]]],
          height: int = 120, width: int = 200,
          table_rgb: tuple[int, int, int] = (120, 110, 100),
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """
    A camera looking straight down at a table 0.8 m away; each box ``(v0, v1, u0, u1, rgb)``
    a top 0.7 m away over rows v0:v1, columns u0:u1. Returns rgb, depth, K and the (H, W)
    label image (0 table, i + 1 box i's top).
    """
    K = np.array([[F_PX, 0, width / 2], [0, F_PX, height / 2], [0, 0, 1]])
    depth = np.full((height, width), TABLE_M, np.float32)
    rgb = np.zeros((height, width, 3), np.uint8)
    rgb[:] = table_rgb
    label = np.zeros((height, width), np.int64)
    for i, (v0, v1, u0, u1, colour) in enumerate(boxes):
        depth[v0:v1, u0:u1] = TOP_M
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
    # The box between the two table pieces is in front of the table's plane: an occluder.
    rgb, depth, K, image = scene([(0, 120, 80, 120, (40, 60, 200))])
    pieces = np.where(image == 0, 1 + (np.arange(image.shape[1]) >= 100)[None, :], 0)
    ev, xyz, labels = evidence(rgb, depth, K, pieces, np.stack([table_plane(), table_plane()]))
    assert not ev.separated(np.array([0]), np.array([1]))
    assert merge_clusters(xyz, labels, np.stack([table_plane(), table_plane()]),
                          veto=ev.separated).num_groups == 1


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
                                     {'free_space_pairs': 0}, {'colour_delta_e': float('nan')}])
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
