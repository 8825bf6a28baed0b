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
    with pytest.raises(ConfigError, match='mix'):
        BenchSceneConfig(mix='both')  # 'both' is the command line's, not a scene mix
    with pytest.raises(ConfigError, match='can_cap_gap_m'):
        BenchSceneConfig(can_cap_gap_m=(0.02, 0.01))


# (kind, placement, size_m, position) of every object as round_scene made them before the
# hard mix existed, printed to 6 decimals: the standard mix must keep drawing exactly these
STANDARD_ROUNDS = {
    (3, 1, 5, 2): [
        ('box', 'table', (0.110146, 0.102746, 0.063512), (-0.046748, 0.011722, 0.0)),
        ('box', 'table', (0.073117, 0.162386, 0.032242), (0.099748, 0.073527, 0.0)),
        ('box', 'table', (0.085878, 0.058396, 0.089370), (-0.194724, 0.009046, 0.0)),
        ('box', 'table', (0.138382, 0.042800, 0.036506), (0.082814, 0.212557, 0.0)),
        ('box', 'table', (0.042666, 0.152642, 0.040370), (0.107180, -0.060432, 0.0)),
        ('cylinder', 'table', (0.042072, 0.078372), (-0.265010, -0.063927, 0.0)),
        ('cylinder', 'table', (0.046309, 0.177313), (0.249576, -0.028193, 0.0)),
    ],
    (0, 2, 4, 3): [
        ('box', 'row', (0.102114, 0.130087, 0.092981), (-0.308742, -0.164055, 0.0)),
        ('box', 'row', (0.104753, 0.130087, 0.092981), (-0.204217, -0.141204, 0.0)),
        ('box', 'row', (0.054195, 0.130087, 0.092981), (-0.123162, -0.123484, 0.0)),
        ('box', 'table', (0.188245, 0.053348, 0.113979), (-0.483206, -0.161483, 0.0)),
        ('cylinder', 'table', (0.037770, 0.064860), (-0.010591, -0.238951, 0.0)),
        ('cylinder', 'table', (0.039154, 0.112072), (0.100610, -0.168304, 0.0)),
        ('cylinder', 'table', (0.044249, 0.116844), (-0.386344, -0.340798, 0.0)),
    ],
}
STANDARD_EYES = {(3, 1, 5, 2): (-0.08622, -0.144587, 0.632213),
                 (0, 2, 4, 3): (-0.235869, -0.148908, 0.664475)}


@pytest.mark.parametrize('key', sorted(STANDARD_ROUNDS))
def test_the_standard_mix_draws_the_scenes_it_always_drew(key):
    seed, round_index, n_boxes, n_cylinders = key
    config = BenchSceneConfig(n_boxes=n_boxes, n_cylinders=n_cylinders)
    assert config.mix == 'standard'
    scene, T = round_scene(seed, round_index, config)
    got = [(o.kind, o.placement, o.size_m, tuple(o.T_world_obj[:3, 3])) for o in scene.objects]
    assert [g[:2] for g in got] == [e[:2] for e in STANDARD_ROUNDS[key]]
    for (_, _, size, position), (_, _, size_ref, position_ref) in zip(
            got, STANDARD_ROUNDS[key], strict=True):
        assert size == pytest.approx(size_ref, abs=1e-6)
        assert position == pytest.approx(position_ref, abs=1e-6)
    assert tuple(T[:3, 3]) == pytest.approx(STANDARD_EYES[key], abs=1e-6)
    assert scene.name == f'grasp_{seed:04d}_{round_index:03d}'


def _gaps_along(boxes: list[SceneObject]) -> np.ndarray:
    """Gaps between neighbours of boxes standing side by side along their own x axes."""
    centres = np.array([o.T_world_obj[:3, 3] for o in boxes])
    widths = np.array([o.size_m[0] for o in boxes])
    along = np.linalg.norm(np.diff(centres, axis=0), axis=1)
    return along - (widths[:-1] + widths[1:]) / 2


def _upright(obj: SceneObject) -> bool:
    return bool(obj.T_world_obj[2, 2] > 1 - 1e-9 and abs(obj.T_world_obj[2, 3]) < 1e-9)


def _can_pairs(scene) -> list[tuple[SceneObject, SceneObject]]:
    cans = [o for o in scene.objects if o.kind == 'cylinder' and _upright(o)]
    pairs = []
    for i, a in enumerate(cans):
        for b in cans[i + 1:]:
            if a.size_m[1] == b.size_m[1]:
                pairs.append((a, b))
    return pairs


@pytest.mark.parametrize('seed', [0, 7])
def test_every_hard_round_holds_every_hard_case(seed):
    config = BenchSceneConfig(mix='hard')
    lo, hi = config.can_cap_gap_m
    for r in range(6):
        scene, T = round_scene(seed, r, config)
        again, T_again = round_scene(seed, r, config)
        assert np.array_equal(T, T_again) and all(
            np.array_equal(a.T_world_obj, b.T_world_obj)
            for a, b in zip(scene.objects, again.objects, strict=True))
        kinds = [o.kind for o in scene.objects]
        assert kinds.count('box') == 5 and kinds.count('cylinder') == 2
        assert [o.object_id for o in scene.objects] == list(range(1, 8))
        # a row of touching boxes of one height and depth
        row = [o for o in scene.objects if o.group_id == 1]
        assert 2 <= len(row) <= 3 and all(o.placement == 'row' and _upright(o) for o in row)
        assert len({o.size_m[2] for o in row}) == 1 and len({o.size_m[1] for o in row}) == 1
        assert np.all((_gaps_along(row) >= 0.0005 - 1e-9) & (_gaps_along(row) <= 0.004 + 1e-9))
        # a pair of identical boxes side by side with a small gap
        pair = [o for o in scene.objects if o.group_id == 2]
        assert len(pair) == 2 and all(o.kind == 'box' and _upright(o) for o in pair)
        assert pair[0].size_m == pair[1].size_m
        assert pair[0].colour == pair[1].colour and pair[0].texture == pair[1].texture
        gap = float(_gaps_along(pair)[0])
        assert config.pair_gap_m[0] - 1e-9 <= gap <= config.pair_gap_m[1] + 1e-9
        # two upright cans of one height, caps lo..hi apart
        pairs = _can_pairs(scene)
        assert len(pairs) == 1
        a, b = pairs[0]
        axes_apart = np.linalg.norm(a.T_world_obj[:2, 3] - b.T_world_obj[:2, 3])
        cap_gap = axes_apart - a.size_m[0] - b.size_m[0]
        assert lo - 1e-9 <= cap_gap <= hi + 1e-9
        # a thin box lying flat with a large footprint
        flat = [o for o in scene.objects if o.kind == 'box' and o.group_id == 0
                and _upright(o) and 0.01 - 1e-9 <= o.size_m[2] <= 0.03 + 1e-9
                and min(o.size_m[:2]) >= 0.12 - 1e-9]
        assert flat
        assert 0.0 <= camera_tilt_deg(T) <= 25.0 + 1e-6
        assert scene.name == f'grasp_hard_{seed:04d}_{r:03d}'


def test_the_hard_mix_is_its_own_stream():
    hard, _ = round_scene(0, 0, BenchSceneConfig(mix='hard'))
    standard, _ = round_scene(0, 0, BenchSceneConfig())
    assert not all(a.size_m == b.size_m for a, b in
                   zip(hard.objects, standard.objects, strict=False))


@pytest.mark.parametrize(('n_boxes', 'n_cylinders', 'row', 'pair', 'can_pairs'), [
    (1, 1, 0, 0, 0), (3, 2, 2, 0, 1), (4, 0, 2, 2, 0), (7, 3, 3, 2, 1)])
def test_small_and_large_hard_rounds_use_what_fits(n_boxes, n_cylinders, row, pair, can_pairs):
    config = BenchSceneConfig(n_boxes=n_boxes, n_cylinders=n_cylinders, mix='hard')
    for r in range(3):
        scene, _ = round_scene(1, r, config)
        kinds = [o.kind for o in scene.objects]
        assert kinds.count('box') == n_boxes and kinds.count('cylinder') == n_cylinders
        rows = [o for o in scene.objects if o.group_id == 1]
        # with 7 boxes the row takes 2 or 3 (the row's third box comes before free boxes)
        assert len(rows) == row or (n_boxes == 7 and len(rows) in (2, 3))
        assert len([o for o in scene.objects if o.group_id == 2]) == pair
        assert len(_can_pairs(scene)) == can_pairs
        flat = [o for o in scene.objects if o.kind == 'box' and o.group_id == 0
                and o.size_m[2] <= 0.03 and min(o.size_m[:2]) >= 0.12 - 1e-9]
        assert len(flat) >= (1 if n_boxes in (1, 3) or n_boxes >= 5 else 0)


def test_hard_rounds_of_six_boxes_have_rows_of_two_and_three():
    config = BenchSceneConfig(n_boxes=6, mix='hard')
    lengths = {len([o for o in round_scene(0, r, config)[0].objects if o.group_id == 1])
               for r in range(8)}
    assert lengths == {2, 3}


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

