"""`moransac grasp --method suctionnet-normal-std`: the normal-STD baseline outside grasp-bench."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import analytic_frame

from moransac_core.errors import ConfigError
from moransac_core.grasp import GraspConfig
from moransac_core.grasp.service import GraspService
from moransac_core.grasp_bench import normal_std
from moransac_core.grasp_bench.normal_std import METHOD, NormalStdPick
from moransac_core.grasp_bench.scenes import scene_from_objects
from moransac_core.inference.frame import PipelineConfig
from moransac_core.io.frames import Frame, save_frame
from moransac_core.synthetic import SyntheticConfig, render_frame
from moransac_core.synthetic.camera import intrinsics
from moransac_core.synthetic.objects import SceneObject
from moransac_core.synthetic.poses import look_at, make_transform

ROOT = Path(__file__).resolve().parents[1]
SMALL = SyntheticConfig(kind='mixed', wall_probability=0.0, image_width_px=160,
                        image_height_px=120, fx_px=153.75, fy_px=153.75, cx_px=80.0,
                        cy_px=60.0, sensor_noise=False, shadows=False)
TOP_Z_M = 0.06
# A 14 x 12 x 6 cm box at the world origin, seen obliquely from 0.55 m.
T_WORLD_CAM = look_at(np.array([0.02, -0.03, 0.55]), np.array([0.0, 0.0, TOP_Z_M]),
                      np.array([0.0, 1.0, 0.0]))


def moransac(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'moransac_core.cli', *args], cwd=ROOT,
                          input=stdin, capture_output=True, text=True, timeout=300)


def box_frame() -> Frame:
    box = SceneObject(0, 'box', (0.14, 0.12, TOP_Z_M),
                      make_transform(np.eye(3), np.zeros(3)), (0.5, 0.5, 0.5))
    return render_frame(scene_from_objects([box]), T_WORLD_CAM, intrinsics(SMALL),
                        np.random.default_rng(0), SMALL)


@pytest.fixture
def box_path(tmp_path: Path) -> Path:
    return save_frame(tmp_path / 'box.npz', box_frame())


@pytest.fixture
def empty_path(tmp_path: Path) -> Path:
    """A frame whose ground truth holds no object: the baseline's region is empty."""
    frame = box_frame()
    return save_frame(tmp_path / 'empty.npz',
                      dataclasses.replace(frame, objects=np.zeros_like(frame.objects)))


def assert_on_the_box_top(reply: dict) -> None:
    assert reply['ok'] is True, reply
    point, normal = np.array(reply['point']), np.array(reply['normal'])
    point_world = T_WORLD_CAM[:3, :3] @ point + T_WORLD_CAM[:3, 3]
    assert abs(point_world[0]) < 0.07 and abs(point_world[1]) < 0.06
    assert point_world[2] == pytest.approx(TOP_Z_M, abs=1e-3)
    assert np.linalg.norm(normal) == pytest.approx(1.0, abs=1e-5)
    top_normal_cam = T_WORLD_CAM[:3, :3].T @ np.array([0.0, 0.0, 1.0])  # world up, camera frame
    assert normal @ top_normal_cam > np.cos(np.deg2rad(5.0))
    assert normal @ -point > 0  # from the surface towards the camera at the origin


def test_one_frame_answers_the_box_top_with_the_plane_methods_keys(box_path: Path) -> None:
    done = moransac('grasp', str(box_path), '--method', METHOD)
    assert done.returncode == 0, done.stderr
    reply = json.loads(done.stdout)
    assert_on_the_box_top(reply)
    assert reply['method'] == METHOD and reply['region'] == 'object_bbox'
    assert reply['cluster'] is None and reply['height_m'] is None and reply['strategy'] is None
    assert 0.0 <= reply['score'] <= 1.0 and reply['seconds'] >= 0.0
    planes = GraspService('fps-postprocess', pipeline=PipelineConfig(num_points=4000))
    plane_reply = planes.grasp_frame(analytic_frame())
    assert plane_reply['ok'] is True
    assert set(reply) == set(plane_reply) | {'region'}


def test_a_frame_without_a_target_answers_ok_false(empty_path: Path) -> None:
    done = moransac('grasp', str(empty_path), '--method', METHOD)
    assert done.returncode == 1, done.stderr
    reply = json.loads(done.stdout)
    assert reply['ok'] is False
    assert reply['reason'] == 'no suction target: no valid pixel in the region'


def test_serve_answers_one_line_per_request(box_path: Path, empty_path: Path) -> None:
    requests = [json.dumps({'frame': str(box_path)}), json.dumps({'frame': str(empty_path)}),
                'not json', json.dumps({'frame': str(box_path)})]
    done = moransac('grasp', '--serve', '--method', METHOD, stdin='\n'.join(requests) + '\n')
    assert done.returncode == 0, done.stderr
    replies = [json.loads(line) for line in done.stdout.splitlines()]
    assert [r['ok'] for r in replies] == [True, False, False, True]
    assert_on_the_box_top(replies[0])
    assert replies[3]['point'] == replies[0]['point']
    assert replies[1]['reason'].startswith('no suction target: ')
    assert 'answered 4 requests' in done.stderr


def test_a_strategy_other_than_the_default_is_refused(box_path: Path) -> None:
    for args in (('grasp', str(box_path)), ('grasp', '--serve')):
        done = moransac(*args, '--method', METHOD, '--strategy', 'seal_aware', stdin='')
        assert done.returncode == 2 and done.stdout == ''
        assert done.stderr.strip().splitlines()[-1] == (
            f'moransac grasp: strategy seal_aware does not apply to {METHOD}: it picks by its '
            'own score, with no segments (leave the strategy at highest_centroid)')
    with pytest.raises(ConfigError, match='does not apply'):
        GraspService(METHOD, GraspConfig(strategy='seal_aware'))


def test_without_ground_truth_the_region_is_the_image_and_normals_face_the_camera(
        monkeypatch: pytest.MonkeyPatch) -> None:
    service = GraspService(METHOD)
    frame = dataclasses.replace(analytic_frame(), objects=None)  # a camera's frame
    reply = service.grasp_frame(frame)
    assert reply['ok'] is True and reply['region'] == 'image'
    assert np.allclose(reply['normal'], (0.0, 0.0, -1.0), atol=1e-6)  # top-down: flat
    # A surface seen edge-on at the image border: the baseline's -z orientation points
    # away from the camera centre there, the answer's normal towards it.
    point, away = np.array([0.3, 0.0, 0.5]), np.array([1.0, 0.0, -0.1]) / np.hypot(1.0, 0.1)
    monkeypatch.setattr(normal_std, 'pick_normal_std',
                        lambda frame, config: (NormalStdPick(point, away, (0, 0), 1.0), '', 0.0))
    turned = service.grasp_frame(frame)
    assert np.allclose(turned['normal'], -away, atol=1e-6)
    assert np.array(turned['normal']) @ -point > 0
