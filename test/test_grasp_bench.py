"""The grasp benchmark's parts: the cup seal judge, settling, round scenes, normal STD."""

from __future__ import annotations

import numpy as np
import pytest

from moransac_core.errors import ConfigError
from moransac_core.grasp_bench.cup import REASONS, CupConfig, SealJudge, judge_seal
from moransac_core.grasp_bench.normal_std import (
    NormalStdConfig,
    _scaled_window,
    organised_points,
    pick_normal_std,
    window_normals,
)
from moransac_core.grasp_bench.scenes import BenchSceneConfig, round_scene, scene_from_objects
from moransac_core.grasp_bench.settle import remove_and_settle
from moransac_core.synthetic import SyntheticConfig, render_frame
from moransac_core.synthetic.camera import camera_tilt_deg, intrinsics
from moransac_core.synthetic.layout import leaning_pose
from moransac_core.synthetic.objects import SceneObject
from moransac_core.synthetic.poses import look_at, make_transform, rot_y

DOWN = np.array([0.0, 0.0, -1.0])
GREY = (0.5, 0.5, 0.5)


def box(x: float, y: float, size: tuple[float, float, float], z: float = 0.0,
        **kwargs) -> SceneObject:
    return SceneObject(0, 'box', size, make_transform(np.eye(3), np.array([x, y, z])), GREY,
                       **kwargs)


def can(x: float, y: float, radius: float, height: float, lying: bool = False) -> SceneObject:
    if lying:  # axis along world x, resting on its side
        T = make_transform(rot_y(np.pi / 2), np.array([x - height / 2, y, radius]))
        return SceneObject(0, 'cylinder', (radius, height), T, GREY, placement='lying')
    return SceneObject(0, 'cylinder', (radius, height),
                       make_transform(np.eye(3), np.array([x, y, 0.0])), GREY)


def tilted(angle_deg: float) -> np.ndarray:
    a = np.deg2rad(angle_deg)
    return np.array([np.sin(a), 0.0, -np.cos(a)])


@pytest.fixture(scope='module')
def judge() -> SealJudge:
    # 1, 2: a row of two touching 10 x 8 x 6 cm boxes with a 2 mm gap at x = 0.050..0.052;
    # 3: an upright can; 4, 5: lying cans of radius 30 and 50 mm; 6: a 2.5 cm wide box
    scene = scene_from_objects([
        box(0.0, 0.0, (0.10, 0.08, 0.06)), box(0.102, 0.0, (0.10, 0.08, 0.06)),
        can(0.0, 0.2, 0.035, 0.12), can(-0.2, -0.15, 0.03, 0.15, lying=True),
        can(-0.2, 0.15, 0.05, 0.15, lying=True), box(0.25, -0.2, (0.025, 0.06, 0.05)),
    ])
    return SealJudge(scene)


def test_centre_of_a_box_top_seals(judge):
    verdict = judge.judge(np.array([0.0, 0.0, 0.06]), DOWN)
    assert verdict.sealed and verdict.reason == 'sealed'
    assert verdict.object_id == 1
    assert verdict.angle_deg == pytest.approx(0.0, abs=1e-3)


def test_the_approach_need_not_be_unit_and_the_point_may_be_above_the_surface(judge):
    assert judge.judge(np.array([0.0, 0.0, 0.07]), 3 * DOWN).sealed


def test_across_the_gap_of_touching_boxes_fails(judge):
    # the centre falls through the 2 mm gap; the rim lands on both coplanar tops
    verdict = judge.judge(np.array([0.051, 0.0, 0.06]), DOWN)
    assert not verdict.sealed
    assert verdict.reason == 'rim spans two objects'
    assert verdict.object_id in (1, 2)
    # beside the gap, the rim still reaches over it
    assert judge.judge(np.array([0.04, 0.0, 0.06]), DOWN).reason == 'rim spans two objects'


def test_near_a_free_edge_fails_and_a_rim_inside_seals(judge):
    assert judge.judge(np.array([-0.04, 0.0, 0.06]), DOWN).reason == 'rim off the edge'
    assert judge.judge(np.array([-0.033, 0.0, 0.06]), DOWN).sealed  # rim 2 mm inside


def test_oblique_approach_fails(judge):
    point = np.array([0.0, 0.0, 0.06])
    verdict = judge.judge(point, tilted(35.0))
    assert verdict.reason == 'approach too oblique'
    assert verdict.angle_deg == pytest.approx(35.0, abs=0.1)
    assert judge.judge(point, tilted(20.0)).sealed


def test_a_can_top_cap_seals(judge):
    verdict = judge.judge(np.array([0.0, 0.2, 0.12]), DOWN)
    assert verdict.sealed and verdict.object_id == 3


@pytest.mark.parametrize(('object_id', 'radius', 'sealed'), [(4, 0.03, False), (5, 0.05, True)])
def test_a_can_side_is_judged_by_curvature(judge, object_id, radius, sealed):
    y = -0.15 if object_id == 4 else 0.15
    verdict = judge.judge(np.array([-0.2, y, 2 * radius]), DOWN)
    assert verdict.object_id == object_id
    assert verdict.sealed is sealed
    assert verdict.reason == ('sealed' if sealed else 'surface too curved')
    r = CupConfig().radius_m
    sagitta = radius - np.sqrt(radius**2 - r**2)  # the rim's span across the curve
    assert verdict.deviation_m == pytest.approx(sagitta, rel=0.1)


def test_an_upright_can_side_from_the_side_is_too_curved(judge):
    verdict = judge.judge(np.array([0.035, 0.2, 0.06]), np.array([-1.0, 0.0, 0.0]))
    assert verdict.reason == 'surface too curved' and verdict.object_id == 3


def test_missing_the_objects(judge):
    verdict = judge.judge(np.array([0.3, 0.3, 0.0]), DOWN)
    assert verdict.reason == 'missed: table' and verdict.object_id == 0
    assert judge.judge(np.array([0.0, 0.0, 1.0]), -DOWN).reason == 'missed: nothing'
    far = judge.judge(np.array([0.0, 0.0, 0.12]), DOWN)  # 6 cm above the top
    assert far.reason == 'no contact within overtravel' and far.object_id == 1
    assert {v.reason for v in (verdict, far)} <= set(REASONS)


def test_the_cup_radius_decides_on_a_narrow_top():
    scene = scene_from_objects([box(0.0, 0.0, (0.025, 0.06, 0.05))])
    point = np.array([0.0, 0.0, 0.05])
    assert judge_seal(scene, point, DOWN).reason == 'rim off the edge'
    assert judge_seal(scene, point, DOWN, CupConfig(radius_m=0.01)).sealed


def test_a_taller_neighbour_in_the_cup_path_spans_two_objects():
    scene = scene_from_objects([box(0.0, 0.0, (0.1, 0.1, 0.05)),
                                box(0.061, 0.0, (0.02, 0.1, 0.15))])
    verdict = judge_seal(scene, np.array([0.04, 0.0, 0.05]), DOWN)
    assert verdict.reason == 'rim spans two objects'


def test_cup_config_is_validated():
    with pytest.raises(ConfigError, match='radius_m'):
        CupConfig(radius_m=-0.01)
    with pytest.raises(ConfigError, match='max_angle_deg'):
        CupConfig(max_angle_deg=95.0)


# ---------------------------------------------------------------- settling


def _base_z(obj: SceneObject) -> float:
    from moransac_core.synthetic.obb import obb_corners

    return float(obb_corners(*obj.oriented_box())[:, 2].min())


def test_a_stacked_box_drops_to_the_table_keeping_its_labels():
    scene = scene_from_objects([
        box(0.0, 0.0, (0.1, 0.1, 0.08)),
        box(0.0, 0.0, (0.06, 0.06, 0.04), z=0.08, placement='stacked', support_id=1),
        box(0.3, 0.0, (0.05, 0.05, 0.05)),
    ])
    settled = remove_and_settle(scene, 1)
    assert [o.object_id for o in settled.objects] == [2, 3]
    dropped = settled.get(2)
    assert _base_z(dropped) == pytest.approx(0.0, abs=1e-9)
    assert dropped.placement == 'table' and dropped.support_id == 0
    assert dropped.segment_labels == scene.get(2).segment_labels
    assert np.array_equal(settled.get(3).T_world_obj, scene.get(3).T_world_obj)
    assert len(scene.objects) == 3  # the input scene is unchanged


def test_a_stack_moves_down_together():
    scene = scene_from_objects([
        box(0.0, 0.0, (0.12, 0.12, 0.10)),
        box(0.0, 0.0, (0.08, 0.08, 0.05), z=0.10, placement='stacked', support_id=1),
        can(0.0, 0.0, 0.03, 0.08),
    ])
    top = scene.objects[2]
    T = top.T_world_obj.copy()
    T[2, 3] = 0.15
    from dataclasses import replace

    scene.objects[2] = replace(top, T_world_obj=T, placement='stacked', support_id=2)
    settled = remove_and_settle(scene, 1)
    assert _base_z(settled.get(2)) == pytest.approx(0.0, abs=1e-9)
    assert _base_z(settled.get(3)) == pytest.approx(0.05, abs=1e-9)
    assert settled.get(3).support_id == 2 and settled.get(3).placement == 'stacked'


def test_a_box_lands_on_what_is_below_it():
    # box 3 rests on box 1 but overhangs box 2 (lower): removing 1 drops it onto 2
    scene = scene_from_objects([
        box(0.0, 0.0, (0.1, 0.1, 0.10)),
        box(0.1, 0.0, (0.1, 0.1, 0.06)),
        box(0.04, 0.0, (0.1, 0.06, 0.03), z=0.10, placement='stacked', support_id=1),
    ])
    dropped = remove_and_settle(scene, 1).get(3)
    assert _base_z(dropped) == pytest.approx(0.06, abs=1e-9)
    assert dropped.support_id == 2 and dropped.placement == 'stacked'


def test_a_leaning_box_falls_flat():
    support = box(0.0, 0.0, (0.1, 0.1, 0.08))
    scene = scene_from_objects([support])
    size = (0.02, 0.08, 0.14)
    T = leaning_pose(scene.objects[0], 0, size, np.deg2rad(25.0), 0.0)
    leaning = SceneObject(0, 'box', size, T, GREY, placement='leaning', support_id=1)
    scene = scene_from_objects([support, leaning])
    fallen = remove_and_settle(scene, 1).get(2)
    assert _base_z(fallen) == pytest.approx(0.0, abs=1e-9)
    corners_z = np.abs(fallen.T_world_obj[2, :3])
    assert corners_z[0] == pytest.approx(1.0)  # the thin axis is vertical
    assert fallen.support_id == 0


# ---------------------------------------------------------------- round scenes


def test_round_scenes_are_seeded_and_hold_the_asked_objects():
    a, T_a = round_scene(3, 1)
    b, T_b = round_scene(3, 1)
    c, _ = round_scene(3, 2)
    assert np.array_equal(T_a, T_b)
    assert all(np.array_equal(x.T_world_obj, y.T_world_obj) for x, y in
               zip(a.objects, b.objects, strict=True))
    assert not all(np.array_equal(x.T_world_obj, y.T_world_obj) for x, y in
                   zip(a.objects, c.objects, strict=False))
    config = BenchSceneConfig(n_boxes=4, n_cylinders=3)
    for r in range(4):
        scene, _ = round_scene(0, r, config)
        kinds = [o.kind for o in scene.objects]
        assert kinds.count('box') == 4 and kinds.count('cylinder') == 3
        assert [o.object_id for o in scene.objects] == list(range(1, 8))


def test_rows_touch_with_equal_heights_and_the_camera_looks_down():
    config = BenchSceneConfig()
    rows = 0
    for r in range(8):
        scene, T = round_scene(0, r, config)
        row = [o for o in scene.objects if o.placement == 'row']
        if row:
            rows += 1
            assert len({o.size_m[2] for o in row}) == 1
            centres = np.array([o.T_world_obj[:3, 3] for o in row])
            widths = np.array([o.size_m[0] for o in row])
            along = np.linalg.norm(np.diff(centres, axis=0), axis=1)
            gaps = along - (widths[:-1] + widths[1:]) / 2
            assert np.all((gaps >= 0.0005 - 1e-9) & (gaps <= 0.004 + 1e-9))
        assert 0.0 <= camera_tilt_deg(T) <= 25.0 + 1e-6
        assert 0.4 < T[2, 3] < 0.7
    assert rows >= 5


def test_scene_config_is_validated():
    with pytest.raises(ConfigError, match='n_boxes'):
        BenchSceneConfig(n_boxes=-1)
    with pytest.raises(ConfigError, match='row_gap_m'):
        BenchSceneConfig(row_gap_m=(0.004, 0.001))


# ---------------------------------------------------------------- normal STD


SMALL = SyntheticConfig(kind='mixed', wall_probability=0.0, image_width_px=160,
                        image_height_px=120, fx_px=153.75, fy_px=153.75, cx_px=80.0,
                        cy_px=60.0, sensor_noise=False, shadows=False)


def test_window_normals_match_a_naive_pca():
    rng = np.random.default_rng(4)
    depth = 0.5 + 0.05 * rng.random((20, 24))
    K = np.array([[100.0, 0, 12], [0, 100.0, 10], [0, 0, 1]])
    points = organised_points(depth, K)
    mask = rng.random(depth.shape) > 0.2
    normals = window_normals(points, mask, 5)
    for v, u in [(10, 12), (3, 4), (17, 20)]:
        if not mask[v, u]:
            continue
        window = np.zeros_like(mask)
        window[max(v - 2, 0):v + 3, max(u - 2, 0):u + 3] = True
        p = points[window & mask]
        _, _, vt = np.linalg.svd(p - p.mean(axis=0))
        n = vt[-1] * (-1 if vt[-1][2] > 0 else 1)
        assert np.allclose(normals[v, u], n, atol=1e-6)


def test_normal_std_picks_the_flat_interior_of_a_box_top():
    scene = scene_from_objects([box(0.0, 0.0, (0.14, 0.12, 0.06))])
    T = look_at(np.array([0.02, -0.03, 0.55]), np.array([0.0, 0.0, 0.06]),
                np.array([0.0, 1.0, 0.0]))
    frame = render_frame(scene, T, intrinsics(SMALL), np.random.default_rng(0), SMALL)
    config = NormalStdConfig()
    pick, reason, _ = pick_normal_std(frame, config)
    assert pick is not None, reason
    # Noise-free depth: the score is 1 up to rounding wherever the std window of every pixel
    # of the smoothing window holds only the top's normal, and at least 0.1 lower elsewhere.
    # Rounding picks among those pixels, so the guarantee is that the pick's std + smooth
    # reach (4 px, about 13 mm here: less than the cup radius, so not a seal) is all top.
    fx = float(frame.K[0, 0])
    reach = (_scaled_window(config.std_window_px, fx) // 2
             + _scaled_window(config.smooth_window_px, fx) // 2)
    v, u = pick.pixel
    around = frame.labels[max(v - reach, 0):v + reach + 1, max(u - reach, 0):u + reach + 1]
    assert around.shape == (2 * reach + 1, 2 * reach + 1)
    assert (around == scene.objects[0].segment_labels[4]).all()
    point_world = T[:3, :3] @ pick.point + T[:3, 3]
    assert abs(point_world[0]) < 0.07 and abs(point_world[1]) < 0.06
    assert point_world[2] == pytest.approx(0.06, abs=1e-3)
    normal_world = T[:3, :3] @ pick.normal
    assert normal_world[2] > np.cos(np.deg2rad(5.0))


def test_normal_std_region_follows_the_original():
    scene = scene_from_objects([box(0.0, 0.0, (0.05, 0.05, 0.05))])
    T = look_at(np.array([0.0, 0.0, 0.5]), np.zeros(3), np.array([0.0, 1.0, 0.0]))
    frame = render_frame(scene, T, intrinsics(SMALL), np.random.default_rng(0), SMALL)
    from moransac_core.grasp_bench.normal_std import normal_std_scores

    inside = normal_std_scores(frame, NormalStdConfig()).region
    rows, cols = np.nonzero(frame.objects > 0)
    assert inside.sum() == (np.ptp(rows) + 1) * (np.ptp(cols) + 1)
    everything = normal_std_scores(frame, NormalStdConfig(region='image')).region
    assert everything.all()
    with pytest.raises(ConfigError, match='std_window_px'):
        NormalStdConfig(std_window_px=24)

