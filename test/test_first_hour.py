"""
What a newcomer meets in the first hour with ``moransac``: the bundled lab frames found from any
working directory and shipped in a pip install, PNG pairs read by ``segment`` and ``grasp``, a
PNG given where an ``.npz`` belongs named for what it is, inf depth read as an invalid pixel,
``bench merge`` over every listed method, units on every limit of the grasp skip reasons.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import analytic_frame
from helpers import run_cli as run

import moransac_core
from moransac_core.errors import FrameError
from moransac_core.grasp import GraspConfig, select_grasp
from moransac_core.io.datasets import DEMO_FRAMES, iter_frame_paths
from moransac_core.io.frames import Frame, frame_from_arrays, load_frame, save_frame

ROOT = Path(__file__).resolve().parents[1]
METHOD = 'o3d-patches'  # no weights, finds the lab frames' planes in about a second


@pytest.fixture
def lab(tmp_path: Path) -> Path:
    """A folder of two of the bundled PNG pairs and their camera file."""
    folder = tmp_path / 'lab'
    folder.mkdir()
    for name in ('0002-color.png', '0002-depth.png', '0003-color.png', '0003-depth.png',
                 'camera_params.json'):
        shutil.copy(DEMO_FRAMES / name, folder / name)
    return folder


# --------------------------------------------------------------------------- 1. bundled frames


def test_bundled_lab_frames_are_package_data() -> None:
    package = Path(moransac_core.__file__).resolve().parent
    assert DEMO_FRAMES.is_absolute() and DEMO_FRAMES.is_relative_to(package)
    colours = sorted(DEMO_FRAMES.glob('*-color.png'))
    assert len(colours) == 9
    assert all(c.with_name(c.name.replace('-color', '-depth')).is_file() for c in colours)
    assert (DEMO_FRAMES / 'LICENSE').is_file() and (DEMO_FRAMES / 'camera_params.json').is_file()
    # The checkout's old path (docs, configs, tests) still reaches the same frames.
    assert (ROOT / 'data' / 'lab_tabletop').resolve() == DEMO_FRAMES


@pytest.fixture(scope='module')
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The site-packages of a pip install of this checkout into a fresh prefix."""
    prefix = tmp_path_factory.mktemp('prefix')
    subprocess.run(
        [sys.executable, '-m', 'pip', 'install', '-q', '--no-deps', '--no-build-isolation',
         '--ignore-installed', '--prefix', str(prefix), str(ROOT)],
        check=True, capture_output=True, text=True)
    return next(prefix.glob('lib/python3*/site-packages'))


def test_installed_bench_lab_runs_outside_the_checkout(installed: Path, tmp_path: Path) -> None:
    env = {**os.environ, 'PYTHONPATH': str(installed)}
    where = subprocess.run(
        [sys.executable, '-c', 'from moransac_core.io.datasets import DEMO_FRAMES; '
         'print(DEMO_FRAMES)'], cwd=tmp_path, env=env, capture_output=True, text=True,
        check=True)
    frames = Path(where.stdout.strip())
    assert frames.is_relative_to(installed), frames  # the pip-installed copy, not the checkout
    assert len(list(frames.glob('*-color.png'))) == 9 and (frames / 'LICENSE').is_file()
    done = subprocess.run(
        [sys.executable, '-m', 'moransac_core.cli', 'bench', 'lab', '--methods', METHOD,
         '--limit', '1', '--repeats', '1', '--quiet'],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f'| {METHOD} |' in done.stdout


# --------------------------------------------------------------------------- 2. PNG pairs


def test_iter_frame_paths_reads_each_pair_once_and_yields_errors(lab: Path) -> None:
    photo = lab / 'photo.png'
    shutil.copy(lab / '0002-color.png', photo)
    items = list(iter_frame_paths([lab / '0002-depth.png', lab / '0002-color.png', photo,
                                   lab / 'absent.npz', lab.parent]))
    names = [name for name, _ in items]
    assert names == ['0002', 'photo', 'absent', str(lab.parent)]
    frame = items[0][1]
    assert isinstance(frame, Frame) and frame.shape == (480, 640)
    assert all(isinstance(item, FrameError) for _, item in items[1:])


def test_segment_reads_a_png_pair_folder_and_a_pair_half(lab: Path, tmp_path: Path) -> None:
    out = tmp_path / 'seg'
    status, err, _ = run('segment', str(lab), '--method', METHOD, '--out', str(out),
                         '--overlay', '--quiet')
    assert status == 0, err
    assert sorted(p.name for p in out.iterdir()) == ['0002.npz', '0002.png', '0003.npz',
                                                     '0003.png']
    with np.load(out / '0002.npz') as result:
        assert result['labels'].shape == (480, 640) and result['labels'].max() >= 2
    one = tmp_path / 'one'
    status, err, _ = run('segment', str(lab / '0003-depth.png'), str(lab / '0003-color.png'),
                         '--method', METHOD, '--out', str(one), '--quiet')
    assert status == 0, err
    assert [p.name for p in one.iterdir()] == ['0003.npz']  # both halves: the frame once


def test_grasp_reads_a_pair_half_and_a_folder(lab: Path) -> None:
    status, err, out = run('grasp', str(lab / '0003-color.png'), '--method', METHOD)
    answer = json.loads(out)
    assert status == (0 if answer['ok'] else 1), err
    assert 'frame' not in answer and ('point' in answer or 'reason' in answer)
    status, err, out = run('grasp', str(lab), '--method', METHOD)
    answers = [json.loads(line) for line in out.splitlines()]
    assert [a['frame'] for a in answers] == ['0002', '0003']
    assert status == (0 if all(a['ok'] for a in answers) else 1), err


# --------------------------------------------------------------------------- 3. PNG as .npz


def test_a_png_given_as_a_frame_file_says_what_it_is(lab: Path, tmp_path: Path) -> None:
    from moransac_core.grasp.service import GraspService

    colour = lab / '0002-color.png'
    with pytest.raises(FrameError) as caught:
        load_frame(colour)
    message = str(caught.value)
    assert message.startswith(f'{colour}: a PNG image, not an .npz frame file')
    assert 'folder' in message and 'pickle' not in message and '\n' not in message
    photo = tmp_path / 'photo.png'  # a PNG of no pair
    shutil.copy(colour, photo)
    status, err, _ = run('segment', str(photo), '--method', METHOD, '--out',
                         str(tmp_path / 'o'))
    assert status == 1 and err.count('\n') == 1
    assert err.startswith(f'{photo}: a PNG image') and 'pickle' not in err
    service = GraspService('ransac')
    reply = service.answer(json.dumps({'frame': str(colour)}))
    assert reply['ok'] is False and 'a PNG image' in reply['reason']


@pytest.mark.parametrize('content', [b'{"fx": 1}', b'\x80\x04K\x01.', b''])
def test_no_frame_error_suggests_unsafe_loading(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / 'thing.npz'
    path.write_bytes(content)  # JSON text, a pickle, an empty file
    with pytest.raises(FrameError, match=r'not a readable \.npz file') as caught:
        load_frame(path)
    assert 'pickle' not in str(caught.value)
    member = tmp_path / 'object.npz'
    np.savez(member, rgb=np.zeros((2, 2, 3), np.uint8), extra=np.array([{}], dtype=object))
    with pytest.raises(FrameError) as caught:
        load_frame(member)
    assert 'allow_pickle' not in str(caught.value) and 'never loaded' in str(caught.value)


# --------------------------------------------------------------------------- 4. inf depth


def _arrays(depth: np.ndarray) -> dict[str, np.ndarray]:
    return {'rgb': np.zeros((*depth.shape, 3), np.uint8), 'depth': depth,
            'K': np.array([[50.0, 0, 2], [0, 50.0, 2], [0, 0, 1]])}


def test_every_non_finite_depth_pixel_is_invalid(tmp_path: Path) -> None:
    depth = np.full((4, 5), 0.8, np.float32)
    depth[0, 0], depth[1, 1], depth[2, 2], depth[3, 3] = np.inf, -np.inf, np.nan, 0.0
    path = tmp_path / 'inf.npz'
    np.savez(path, **_arrays(depth))
    frame = load_frame(path)
    invalid = np.zeros((4, 5), bool)
    invalid[[0, 1, 2, 3], [0, 1, 2, 3]] = True
    assert (frame.depth_m[invalid] == 0).all() and (frame.depth_m[~invalid] > 0.79).all()
    for fill in (np.inf, -np.inf):
        with pytest.raises(FrameError, match='no valid pixel'):
            frame_from_arrays(_arrays(np.full((4, 5), fill, np.float32)), 'f.npz')
    with pytest.raises(FrameError, match='beyond float32'):  # not a sensor's inf: wrong units
        frame_from_arrays(_arrays(np.full((4, 5), 1e300)), 'f.npz')


def test_ros_32fc1_depth_treats_inf_the_same_way() -> None:
    pytest.importorskip('sensor_msgs.msg')
    from sensor_msgs.msg import CameraInfo

    from moransac_ros.conversions import numpy_to_image, rgbd_frame

    frame = analytic_frame(12, 16)
    depth = frame.depth_m.copy()
    depth[0, :] = np.inf
    info = CameraInfo(height=12, width=16, k=frame.K.reshape(-1).tolist())
    converted = rgbd_frame(numpy_to_image(frame.rgb, 'rgb8'), numpy_to_image(depth, '32FC1'),
                           info, 'f')
    assert (converted.depth_m[0] == 0).all()
    np.testing.assert_array_equal(converted.depth_m[1:], frame.depth_m[1:])


# --------------------------------------------------------------------------- 5. bench merge


def test_bench_merge_runs_every_listed_method(tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    from moransac_core.inference import MORansacConfig, MORansacSegmenter, methods

    built = []

    def small(name: str, **_: object) -> MORansacSegmenter:  # each a quick MO-RANSAC
        built.append(name)
        return MORansacSegmenter(MORansacConfig(variant='fps-postprocess', seeds_per_part=8))

    monkeypatch.setattr(methods, 'make_segmenter', small)
    save_frame(tmp_path / 'in' / 'a.npz', analytic_frame())
    report = tmp_path / 'merge.json'
    status, err, out = run('bench', 'merge', '--methods', 'fps-postprocess,mo-ransac',
                           '--frames', str(tmp_path / 'in'), '--sizes', '256,512',
                           '--repeats', '1', '--json', str(report))
    assert status == 0, err
    assert built == ['fps-postprocess', 'mo-ransac']
    rows = json.loads(report.read_text())['rows']
    assert [(row['method'], row['points']) for row in rows] == [
        ('fps-postprocess', 256), ('fps-postprocess', 512), ('mo-ransac', 256),
        ('mo-ransac', 512)]
    assert '| method | points |' in out


def test_bench_merge_refuses_a_method_without_a_merge() -> None:
    status, err, _ = run('bench', 'merge', '--methods', 'mo-ransac,ransac')
    assert status == 2 and err.count('\n') == 1
    assert 'ransac: no merge stage' in err and 'fps-postprocess' in err


# --------------------------------------------------------------------------- 6. skip reasons


def _patch(rng: np.random.Generator, centre, u, v, size: float, n: int,
           noise: float) -> np.ndarray:
    a, b = rng.uniform(-size / 2, size / 2, (2, n))
    points = np.asarray(centre) + np.outer(a, u) + np.outer(b, v)
    return points + rng.normal(0, noise, points.shape)


def test_every_limit_in_a_skip_reason_has_its_unit() -> None:
    rng = np.random.default_rng(0)
    x, y, z = np.eye(3)
    parts = [_patch(rng, (0, 0, 0.8), x, y, 0.6, 4000, 0.0005),   # 1: the table
             _patch(rng, (0, -0.15, 0.6), x, z, 0.1, 600, 0.0005),  # 2: a side, edge-on
             _patch(rng, (0.1, 0.1, 0.7), x, y, 0.15, 600, 0.01)]   # 3: rough, not planar
    xyz = np.concatenate(parts)
    labels = np.repeat([1, 2, 3], [len(p) for p in parts])
    config = GraspConfig()
    reasons = {s.label: s.reason for s in select_grasp(xyz, labels, config).skipped}
    assert re.fullmatch(rf'tilted \d+ deg from the table, over {config.max_tilt_deg:g} deg',
                        reasons[2]), reasons[2]
    assert re.fullmatch(rf'not planar \(RMS [\d.]+ mm, over {config.max_plane_rms_m * 1e3:g} '
                        r'mm\)', reasons[3]), reasons[3]
