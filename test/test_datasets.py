"""Dataset readers on tiny layouts written into tmp_path, and on the real lab frame."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from moransac_core.errors import FrameError
from moransac_core.io.datasets import (
    PRIMESENSE_DEFAULT_K,
    detect_layout,
    intrinsics_from_organized_cloud,
    intrinsics_from_pcd,
    iter_frames,
    load_ocid_frame,
    load_osd_frame,
    load_png_pair,
    read_camera_params,
    read_label_png,
    save_label_png,
)
from moransac_core.io.frames import Frame, save_frame

H, W = 6, 8
LAB = Path(__file__).resolve().parents[1] / 'data' / 'lab_tabletop'
FIXTURE_K = np.array([[50.0, 0, 3.5], [0, 52.0, 2.5], [0, 0, 1]])

# --------------------------------------------------------------------------- writers


def depth_mm(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    depth = rng.integers(400, 1600, (H, W)).astype(np.uint16)
    depth[0, :3] = 0  # invalid
    return depth


def colour(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (H, W, 3), dtype=np.uint8)


def write_png(path: Path, array: np.ndarray) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(array).save(path)
    return path


def write_pcd(path: Path, depth: np.ndarray, K: np.ndarray) -> Path:
    """An organised ASCII PCD of ``depth`` (mm) seen through K; invalid pixels are NaN."""
    v, u = np.mgrid[0:depth.shape[0], 0:depth.shape[1]]
    z = np.where(depth > 0, depth / 1000.0, np.nan)
    xyz = np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], -1)
    lines = [
        '# .PCD v0.7 - Point Cloud Data file format', 'VERSION 0.7', 'FIELDS x y z',
        'SIZE 4 4 4', 'TYPE F F F', 'COUNT 1 1 1', f'WIDTH {depth.shape[1]}',
        f'HEIGHT {depth.shape[0]}', 'VIEWPOINT 0 0 0 1 0 0 0', f'POINTS {depth.size}',
        'DATA ascii',
    ]
    for point in xyz.reshape(-1, 3):
        lines.append(' '.join('nan' if np.isnan(c) else f'{c:.9g}' for c in point))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('\n'.join(lines) + '\n')
    return path


def expected_metres(raw: np.ndarray) -> np.ndarray:
    return raw.astype(np.float32) * np.float32(0.001)


def write_camera_params(folder: Path, K: np.ndarray = FIXTURE_K) -> Path:
    params = {'img_width': W, 'img_height': H, 'fx': K[0, 0], 'fy': K[1, 1],
              'x_offset': K[0, 2], 'y_offset': K[1, 2]}
    path = folder / 'camera_params.json'
    path.write_text(json.dumps(params))
    return path


def collect(path: Path, **kwargs) -> dict[str, Frame | FrameError]:
    return dict(iter_frames(path, **kwargs))


def test_pil_writes_uint16_as_16_bit_png(tmp_path: Path) -> None:
    path = write_png(tmp_path / 'd.png', depth_mm())
    with Image.open(path) as image:
        assert image.mode == 'I;16'
        np.testing.assert_array_equal(np.asarray(image), depth_mm())


# --------------------------------------------------------------------------- npz


def test_npz_folder_with_a_corrupt_file(tmp_path: Path) -> None:
    frames = {}
    for index in range(2):
        frame = Frame(rgb=colour(index), depth_m=expected_metres(depth_mm(index)), K=FIXTURE_K,
                      labels=np.full((H, W), index, np.int32))
        save_frame(tmp_path / f'frame_{index}.npz', frame)
        frames[f'frame_{index}'] = frame
    (tmp_path / 'frame_1b.npz').write_bytes(b'PK\x03\x04 truncated')
    assert detect_layout(tmp_path) == 'npz_dir'
    items = list(iter_frames(tmp_path))
    assert [name for name, _ in items] == ['frame_0', 'frame_1', 'frame_1b']
    loaded = dict(items)
    for name, frame in frames.items():
        np.testing.assert_array_equal(loaded[name].depth_m, frame.depth_m)
        np.testing.assert_array_equal(loaded[name].labels, frame.labels)
        np.testing.assert_array_equal(loaded[name].K, FIXTURE_K)
        assert loaded[name].name == name
    error = loaded['frame_1b']
    assert isinstance(error, FrameError) and 'frame_1b.npz' in str(error)


def test_single_npz_file(tmp_path: Path) -> None:
    frame = Frame(rgb=colour(), depth_m=expected_metres(depth_mm()), K=FIXTURE_K)
    path = save_frame(tmp_path / 'one.npz', frame)
    assert detect_layout(path) == 'npz'
    (name, loaded), = iter_frames(path)
    assert name == 'one'
    np.testing.assert_array_equal(loaded.depth_m, frame.depth_m)


# --------------------------------------------------------------------------- PNG pairs


def test_png_pairs_exact_values_and_bad_items(tmp_path: Path) -> None:
    write_camera_params(tmp_path)
    for index in range(4):
        write_png(tmp_path / f'{index:04d}-color.png', colour(index))
        write_png(tmp_path / f'{index:04d}-depth.png', depth_mm(index))
    (tmp_path / '0001-depth.png').write_bytes(b'\x89PNG\r\n\x1a\n garbage')  # corrupt
    (tmp_path / '0002-depth.png').unlink()  # missing
    write_png(tmp_path / '0003-depth.png', (depth_mm(3) // 10).astype(np.uint8))  # 8-bit
    write_png(tmp_path / '0004-color.png', colour(4))
    write_png(tmp_path / '0004-depth.png', depth_mm(4))
    assert detect_layout(tmp_path) == 'png_pairs'
    items = collect(tmp_path)
    assert list(items) == ['0000', '0001', '0002', '0003', '0004']
    for name in ('0000', '0004'):
        frame = items[name]
        assert isinstance(frame, Frame) and frame.name == name
        np.testing.assert_array_equal(frame.depth_m, expected_metres(depth_mm(int(name))))
        np.testing.assert_allclose(frame.depth_m, depth_mm(int(name)) / 1000.0, rtol=1e-6)
        np.testing.assert_array_equal(frame.rgb, colour(int(name)))
        np.testing.assert_array_equal(frame.K, FIXTURE_K)
        assert frame.labels is None and frame.objects is None
    assert 'unreadable depth image' in str(items['0001'])
    assert '0001-depth.png' in str(items['0001'])
    assert 'no such depth file' in str(items['0002'])
    assert '16-bit' in str(items['0003']) and 'mode L' in str(items['0003'])


def test_load_png_pair_checks_size_and_scale(tmp_path: Path) -> None:
    camera = write_camera_params(tmp_path)
    c = write_png(tmp_path / 'a-color.png', colour())
    d = write_png(tmp_path / 'a-depth.png', depth_mm())
    frame = load_png_pair(c, d, camera, depth_scale=0.0001)
    np.testing.assert_array_equal(frame.depth_m, depth_mm().astype(np.float32) * np.float32(1e-4))
    assert frame.name == 'a'
    small = write_png(tmp_path / 'b-color.png', colour()[:4])
    with pytest.raises(FrameError, match='says 8x6'):
        load_png_pair(small, d, camera)


def test_png_pairs_need_a_good_camera_file(tmp_path: Path) -> None:
    write_png(tmp_path / '0000-color.png', colour())
    write_png(tmp_path / '0000-depth.png', depth_mm())
    with pytest.raises(FrameError, match='no such camera parameter file'):
        iter_frames(tmp_path)  # raised at the call, before iterating
    (tmp_path / 'camera_params.json').write_text(json.dumps({'fx': 1.0}))
    with pytest.raises(FrameError, match='missing camera key'):
        iter_frames(tmp_path)
    (tmp_path / 'camera_params.json').write_text('{not json')
    with pytest.raises(FrameError, match='not a readable JSON'):
        read_camera_params(tmp_path / 'camera_params.json')


# --------------------------------------------------------------------------- OCID


def make_ocid(root: Path) -> dict[str, Path]:
    """Two sequences, one table and one floor scene, three frames in all."""
    seqs = {
        'table': root / 'ARID20' / 'table' / 'top' / 'seq01',
        'floor': root / 'YCB10' / 'floor' / 'bottom' / 'mixed' / 'seq03',
    }
    label = np.zeros((H, W), np.uint8)
    label[:, 2:], label[:, 4:], label[3:, 5:], label[0, 7] = 1, 2, 3, 4  # 1 floor, 2 table
    for scene, seq in seqs.items():
        stems = ['result_a', 'result_b'] if scene == 'table' else ['result_c']
        for index, stem in enumerate(stems):
            write_png(seq / 'rgb' / f'{stem}.png', colour(index))
            write_png(seq / 'depth' / f'{stem}.png', depth_mm(index))
            write_png(seq / 'label' / f'{stem}.png', label)
            write_pcd(seq / 'pcd' / f'{stem}.pcd', depth_mm(index), FIXTURE_K)
    planes = np.arange(H * W, dtype=np.int64).reshape(H, W) % 5
    planes[0, 0] = -1
    save_label_png(seqs['table'] / 'plane_labels' / 'result_a.png', planes)
    return seqs


def test_ocid_tree(tmp_path: Path) -> None:
    seqs = make_ocid(tmp_path)
    assert detect_layout(tmp_path) == 'ocid'
    assert detect_layout(tmp_path / 'ARID20') == 'ocid'
    assert detect_layout(seqs['table']) == 'ocid'
    items = collect(tmp_path)
    assert list(items) == ['ARID20/table/top/seq01/result_a', 'ARID20/table/top/seq01/result_b',
                           'YCB10/floor/bottom/mixed/seq03/result_c']
    a, b, c = items.values()
    np.testing.assert_array_equal(a.depth_m, expected_metres(depth_mm(0)))
    np.testing.assert_array_equal(b.depth_m, expected_metres(depth_mm(1)))
    np.testing.assert_array_equal(a.rgb, colour(0))
    for frame in (a, b, c):
        np.testing.assert_allclose(frame.K, FIXTURE_K, atol=1e-4)  # fitted to the .pcd
    # Table scene: floor (1) and table (2) are background; floor scene: only floor (1).
    assert set(np.unique(a.objects)) == {0, 3, 4}
    assert set(np.unique(c.objects)) == {0, 2, 3, 4}
    expected_planes = np.arange(H * W).reshape(H, W) % 5
    expected_planes[0, 0] = -1
    np.testing.assert_array_equal(a.labels, expected_planes)
    assert b.labels is None and c.labels is None  # no plane_labels file: plane GT unknown
    assert a.name == 'ARID20/table/top/seq01/result_a'


def test_ocid_frame_options_and_fallback_intrinsics(tmp_path: Path, caplog) -> None:
    seqs = make_ocid(tmp_path)
    rgb = seqs['table'] / 'rgb' / 'result_a.png'
    kept = load_ocid_frame(rgb, keep_support=True)
    assert set(np.unique(kept.objects)) == {0, 1, 2, 3, 4}
    np.testing.assert_array_equal(load_ocid_frame(rgb, K=2 * FIXTURE_K).K[:2], 2 * FIXTURE_K[:2])
    (seqs['table'] / 'pcd' / 'result_a.pcd').unlink()
    with caplog.at_level(logging.WARNING, logger='moransac_core.io.datasets'):
        frame = load_ocid_frame(rgb)
    np.testing.assert_array_equal(frame.K, PRIMESENSE_DEFAULT_K)
    assert 'nominal PrimeSense' in caplog.text


def test_ocid_bad_item_does_not_stop_the_batch(tmp_path: Path) -> None:
    seqs = make_ocid(tmp_path)
    (seqs['table'] / 'rgb' / 'result_a.png').write_bytes(b'not a png at all')
    good = seqs['table'] / 'depth' / 'result_b.png'
    (seqs['table'] / 'depth' / 'result_b.png').write_bytes(good.read_bytes()[:60])  # truncated
    items = collect(tmp_path)
    assert len(items) == 3
    a, b, c = items.values()
    assert isinstance(a, FrameError) and 'rgb/result_a.png' in str(a)
    assert isinstance(b, FrameError) and 'depth/result_b.png' in str(b)
    assert isinstance(c, Frame)


# --------------------------------------------------------------------------- OSD


def make_osd(root: Path) -> None:
    for index, name in enumerate(['learn10', 'learn2', 'test0']):
        write_png(root / 'image_color' / f'{name}.png', colour(index))
        write_png(root / 'disparity' / f'{name}.png', depth_mm(index))
        write_png(root / 'annotation' / f'{name}.png', np.full((H, W), index, np.uint8))


def test_osd_layout(tmp_path: Path, caplog) -> None:
    make_osd(tmp_path)
    assert detect_layout(tmp_path) == 'osd'
    with caplog.at_level(logging.WARNING, logger='moransac_core.io.datasets'):
        items = collect(tmp_path)
    assert list(items) == ['learn2', 'learn10', 'test0']  # natural order
    frame = items['learn10']
    np.testing.assert_array_equal(frame.depth_m, expected_metres(depth_mm(0)))
    np.testing.assert_array_equal(frame.objects, np.zeros((H, W)))
    np.testing.assert_array_equal(items['test0'].objects, np.full((H, W), 2))
    np.testing.assert_array_equal(frame.K, PRIMESENSE_DEFAULT_K)  # no pcd/: Kinect v1 nominal
    assert frame.labels is None
    assert caplog.text.count('nominal PrimeSense') == 1  # one camera: warned once
    # A .pcd, or an explicit K, sets the intrinsics.
    write_pcd(tmp_path / 'pcd' / 'learn2.pcd', depth_mm(1), FIXTURE_K)
    np.testing.assert_allclose(collect(tmp_path)['test0'].K, FIXTURE_K, atol=1e-4)
    np.testing.assert_array_equal(collect(tmp_path, K=3 * FIXTURE_K)['learn2'].K[0, 0], 150.0)
    save_label_png(tmp_path / 'plane_labels' / 'test0.png', np.ones((H, W), int))
    np.testing.assert_array_equal(load_osd_frame(tmp_path / 'image_color' / 'test0.png').labels,
                                  np.ones((H, W)))


# --------------------------------------------------------------------------- detection, helpers


def test_detect_layout_rejects_unknown_paths(tmp_path: Path) -> None:
    with pytest.raises(FrameError, match='no such file or directory'):
        detect_layout(tmp_path / 'absent')
    with pytest.raises(FrameError, match='no such file or directory'):
        iter_frames(tmp_path / 'absent')
    with pytest.raises(FrameError, match='no recognised layout'):
        detect_layout(tmp_path)
    (tmp_path / 'notes.txt').write_text('x')
    with pytest.raises(FrameError, match='not a frame file'):
        detect_layout(tmp_path / 'notes.txt')


def test_label_png_round_trip(tmp_path: Path) -> None:
    labels = np.array([[-1, 0, 1, 65534]] * 2)
    path = save_label_png(tmp_path / 'l.png', labels)
    np.testing.assert_array_equal(read_label_png(path), labels)
    assert read_label_png(path).dtype == np.int32
    with pytest.raises(ValueError, match=r'-1\.\.65534'):
        save_label_png(tmp_path / 'bad.png', np.array([[-2]]))
    write_png(tmp_path / 'rgb.png', colour())
    with pytest.raises(FrameError, match='single-channel'):
        read_label_png(tmp_path / 'rgb.png')


def test_intrinsics_fit() -> None:
    v, u = np.mgrid[0:H, 0:W]
    z = 1.0 + 0.1 * u
    xyz = np.stack([(u - 3.5) * z / 50.0, (v - 2.5) * z / 52.0, z], -1)
    xyz[0, 0] = np.nan
    np.testing.assert_allclose(intrinsics_from_organized_cloud(xyz), FIXTURE_K, atol=1e-9)
    with pytest.raises(ValueError, match='not a pinhole'):
        intrinsics_from_organized_cloud(xyz + np.random.default_rng(0).normal(0, 0.2, xyz.shape))
    with pytest.raises(ValueError, match='valid points'):
        intrinsics_from_organized_cloud(np.full((H, W, 3), np.nan))


def test_intrinsics_from_pcd_errors(tmp_path: Path) -> None:
    pcd = write_pcd(tmp_path / 'a.pcd', depth_mm(), FIXTURE_K)
    with pytest.raises(FrameError, match='not an organised 4x3 cloud'):
        intrinsics_from_pcd(pcd, (3, 4))
    (tmp_path / 'bad.pcd').write_text('garbage')
    with pytest.raises(FrameError, match='unreadable or empty'):
        intrinsics_from_pcd(tmp_path / 'bad.pcd', (H, W))


# --------------------------------------------------------------------------- the real lab data


def test_real_lab_frame() -> None:
    frame = load_png_pair(LAB / '0000-color.png', LAB / '0000-depth.png',
                          LAB / 'camera_params.json')
    assert frame.shape == (480, 640) and frame.rgb.shape == (480, 640, 3)
    np.testing.assert_array_equal(frame.K, [[612.937, 0, 322.549], [0, 613.173, 248.158],
                                            [0, 0, 1]])
    valid = frame.depth_m > 0
    assert 0.3 < float(np.median(frame.depth_m[valid])) < 2.0
    assert 0.0 < 1.0 - valid.mean() < 0.3  # some holes, mostly valid (7.9 % here)
    with Image.open(LAB / '0000-depth.png') as image:
        raw = np.asarray(image)
    np.testing.assert_array_equal(frame.depth_m, expected_metres(raw))


def test_real_lab_folder() -> None:
    items = collect(LAB)
    assert list(items) == [f'{i:04d}' for i in range(9)]
    assert all(isinstance(frame, Frame) and frame.shape == (480, 640)
               for frame in items.values())
