"""
Readers of the real robot-picking frames (ARC 2017 totes, an APC 2016 shelf bin,
6dof-graspnet's ``.npy`` boxes): each format written here by hand and read back exactly, the
unsafe parts refused, and the seven frames of ``shared/data`` where that folder is present.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from moransac_core.errors import FrameError
from moransac_core.io.datasets import detect_layout, iter_frames
from moransac_core.io.picking_datasets import (
    iter_picking_frames,
    load_apc_frame,
    load_npy_frame,
    read_apc_depth_png,
)

SHARED = Path(__file__).resolve().parents[2] / 'shared' / 'data'
K = np.array([[616.5, 0.0, 311.4], [0.0, 616.5, 231.1], [0.0, 0.0, 1.0]])


def _colour(path: Path, shape: tuple[int, int]) -> np.ndarray:
    rgb = np.random.default_rng(0).integers(0, 256, (*shape, 3), dtype=np.uint8)
    Image.fromarray(rgb).save(path)
    return rgb


def _matrix(matrix: np.ndarray) -> str:
    return ''.join(' ' + '\t  '.join(f'{v:.8e}' for v in row) + '\t\n' for row in matrix)


def test_an_arc_folder_reads_tenths_of_millimetres_and_skips_the_empty_tote(
        tmp_path: Path) -> None:
    demo = tmp_path / 'suction' / 'demo'
    demo.mkdir(parents=True)
    depth = np.zeros((6, 8), np.uint16)
    depth[1:, 2:] = 6500  # 0.65 m
    depth[0, 0] = 4321
    for name in ('test-image', 'test-background'):
        _colour(demo / f'{name}.color.png', depth.shape)
        Image.fromarray(depth).save(demo / f'{name}.depth.png')
    (demo / 'test-camera-intrinsics.txt').write_text(_matrix(K))
    assert detect_layout(tmp_path) == 'arc'
    ((name, frame),) = iter_frames(tmp_path)
    assert name == 'suction/demo/test-image' and not isinstance(frame, FrameError)
    assert frame.depth_m[3, 4] == pytest.approx(0.65) and frame.depth_m[0, 0] == pytest.approx(
        0.4321) and frame.depth_m[0, 1] == 0.0
    assert np.allclose(frame.K, K)
    assert [n for n, _ in iter_picking_frames(tmp_path, backgrounds=True)] == [
        'suction/demo/test-background', 'suction/demo/test-image']


def _rotate_left_3(tenths: np.ndarray) -> np.ndarray:
    """The APC toolbox's encoding of 0.1 mm depth, the inverse of its readDepth.m."""
    value = tenths.astype(np.uint32)
    return (((value << 3) | (value >> 13)) & 0xFFFF).astype(np.uint16)


def test_an_apc_scene_undoes_the_bit_rotation_and_takes_the_colour_camera(
        tmp_path: Path) -> None:
    tenths = np.array([[0, 1, 4700, 8191], [8192, 18000, 40000, 65535]], np.uint16)
    _colour(tmp_path / 'frame-000007.color.png', tenths.shape)
    Image.fromarray(_rotate_left_3(tenths)).save(tmp_path / 'frame-000007.depth.png')
    depth_K = np.array([[477.6, 0.0, 314.2], [0.0, 477.6, 245.9], [0.0, 0.0, 1.0]])
    (tmp_path / 'cam.info.txt').write_text(
        '# Environment: shelf\n# Bin ID: B\n\n# Color camera intrinsic matrix\n' + _matrix(K)
        + '\n# Depth camera intrinsic matrix\n' + _matrix(depth_K))
    assert read_apc_depth_png(tmp_path / 'frame-000007.depth.png') == pytest.approx(
        tenths.astype(float) * 1e-4)
    frame = load_apc_frame(tmp_path / 'frame-000007.color.png')
    assert np.allclose(frame.K, K)  # not the depth camera's: the depth is aligned to colour
    assert detect_layout(tmp_path) == 'apc'


def test_an_npy_frame_loads_and_a_pickle_that_runs_code_does_not(tmp_path: Path) -> None:
    depth = np.full((4, 5), 0.5, np.float32)
    depth[0, 0] = np.nan
    item = {'image': np.zeros((4, 5, 3), np.uint8), 'depth': depth, 'intrinsics_matrix': K,
            'smoothed_object_pc': np.zeros((3, 3)), 'base_to_camera_rt': 'base_to_camera_rt'}
    np.save(tmp_path / 'box.npy', np.array(item, dtype=object), allow_pickle=True)
    frame = load_npy_frame(tmp_path / 'box.npy')
    assert frame.depth_m[0, 0] == 0.0 and frame.depth_m[1, 1] == pytest.approx(0.5)
    assert np.allclose(frame.K, K) and detect_layout(tmp_path / 'box.npy') == 'npy'

    marker = tmp_path / 'ran'

    class RunsCode:
        def __reduce__(self) -> tuple[object, tuple[str]]:
            return os.mkdir, (str(marker),)

    evil = tmp_path / 'evil.npy'
    with open(evil, 'wb') as handle:
        np.lib.format.write_array_header_1_0(
            handle, {'descr': '|O', 'fortran_order': False, 'shape': ()})
        pickle.dump(RunsCode(), handle, protocol=2)
    with pytest.raises(FrameError, match='mkdir is not allowed'):
        load_npy_frame(evil)
    assert not marker.exists()
    names = {name: isinstance(frame, FrameError) for name, frame in iter_frames(tmp_path)}
    assert names == {'box': False, 'evil': True}  # the bad file reported, the good one read


@pytest.mark.parametrize('content, message', [
    (b'not a numpy file', 'unreadable frame file'),
    (None, 'not a pickled frame dict'),
])
def test_a_bad_npy_file_is_one_clear_error(tmp_path: Path, content: bytes | None,
                                           message: str) -> None:
    path = tmp_path / 'bad.npy'
    if content is None:
        np.save(path, np.zeros(3))
    else:
        path.write_bytes(content)
    with pytest.raises(FrameError, match=message):
        load_npy_frame(path)


def test_an_arc_frame_without_intrinsics_or_depth_is_named(tmp_path: Path) -> None:
    _colour(tmp_path / 'input-0.color.png', (4, 4))
    (tmp_path / 'camera-0.intrinsics.txt').write_text('1 2\n3 4\n')
    ((_, error),) = iter_picking_frames(tmp_path)
    assert isinstance(error, FrameError) and 'expected a 3x3 matrix' in str(error)
    (tmp_path / 'camera-0.intrinsics.txt').write_text(_matrix(K))
    ((_, error),) = iter_picking_frames(tmp_path)
    assert isinstance(error, FrameError) and 'input-0.depth.png' in str(error)


@pytest.mark.skipif(not SHARED.is_dir(), reason='no shared/data next to the checkout')
@pytest.mark.parametrize('folder, layout, count, metres', [
    ('arc_tote', 'arc', 2, (0.1, 1.4)),
    ('apc_shelf', 'apc', 3, (0.05, 1.9)),
    ('single_boxes', 'npy', 2, (0.3, 0.95)),
])
def test_the_seven_shared_frames_load(folder: str, layout: str, count: int,
                                      metres: tuple[float, float]) -> None:
    assert detect_layout(SHARED / folder) == layout
    frames = list(iter_frames(SHARED / folder))
    assert len(frames) == count
    for name, frame in frames:
        assert not isinstance(frame, FrameError), (name, frame)
        valid = frame.depth_m[frame.depth_m > 0]
        assert frame.rgb.shape == (480, 640, 3) and len(valid) > 0.2 * frame.depth_m.size
        assert metres[0] <= valid.min() and valid.max() <= metres[1], (name, valid.min(),
                                                                       valid.max())
        assert 600 < frame.K[0, 0] < 630  # RealSense-class colour cameras
