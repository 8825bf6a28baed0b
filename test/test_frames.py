"""Frame ``.npz`` files: bad input raises one-line FrameErrors naming the file; round trips."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from moransac_core.errors import FrameError
from moransac_core.io.frames import Frame, frame_from_arrays, load_frame, save_frame

H, W = 6, 8
K_GOOD = np.array([[50.0, 0, 3.5], [0, 50.0, 2.5], [0, 0, 1]])


def good_arrays() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.4, 1.2, (H, W)).astype(np.float32)
    depth[0, 0] = 0.0
    return {
        'rgb': rng.integers(0, 256, (H, W, 3), dtype=np.uint8),
        'depth': depth,
        'K': K_GOOD.copy(),
        'labels': rng.integers(-1, 4, (H, W)).astype(np.int32),
        'objects': rng.integers(0, 3, (H, W)).astype(np.int32),
        'normals': rng.normal(size=(H, W, 3)).astype(np.float32),
    }


def write(tmp_path: Path, arrays: dict[str, np.ndarray], name: str = 'frame.npz') -> Path:
    path = tmp_path / name
    np.savez(path, **arrays)
    return path


def assert_frame_error(path: Path, match: str) -> None:
    with pytest.raises(FrameError, match=match) as info:
        load_frame(path)
    message = str(info.value)
    assert str(path) in message, f'message does not name the file: {message}'
    assert '\n' not in message, f'message is not one line: {message!r}'


@pytest.mark.parametrize('key', ['rgb', 'depth', 'K'])
def test_missing_key(tmp_path: Path, key: str) -> None:
    arrays = good_arrays()
    del arrays[key]
    assert_frame_error(write(tmp_path, arrays), f"missing key '{key}'")


@pytest.mark.parametrize(('key', 'value', 'match'), [
    ('rgb', np.zeros((H, W, 3), np.float32), 'rgb must be uint8'),
    ('depth', np.ones((H, W), bool), 'neither float nor uint16'),
    ('depth', np.ones((H, W), np.uint16), 'needs depth_scale'),
    ('labels', np.zeros((H, W), np.float32), 'labels must be an integer array'),
    ('objects', np.zeros((H, W), np.float64), 'objects must be an integer array'),
    ('K', np.array([['a'] * 3] * 3), 'K must be a numeric'),
])
def test_wrong_dtype(tmp_path: Path, key: str, value: np.ndarray, match: str) -> None:
    arrays = good_arrays()
    arrays[key] = value
    assert_frame_error(write(tmp_path, arrays), match)


@pytest.mark.parametrize(('key', 'value', 'match'), [
    ('rgb', np.zeros((H, W), np.uint8), r'rgb must be \(H, W, 3\)'),
    ('rgb', np.zeros((H, W, 4), np.uint8), r'rgb must be \(H, W, 3\)'),
    ('depth', np.ones((H - 1, W), np.float32), 'does not match rgb'),
    ('depth', np.ones((H, W, 1), np.float32), r'depth must be \(H, W\)'),
    ('K', np.eye(3)[:2], r'K must be a finite \(3, 3\) matrix'),
    ('labels', np.zeros((H, W + 1), np.int32), 'labels shape'),
    ('normals', np.zeros((H, W), np.float32), 'normals shape'),
])
def test_wrong_shape(tmp_path: Path, key: str, value: np.ndarray, match: str) -> None:
    arrays = good_arrays()
    arrays[key] = value
    assert_frame_error(write(tmp_path, arrays), match)


def test_infinite_depth_is_invalid_and_non_finite_intrinsics(tmp_path: Path) -> None:
    arrays = good_arrays()
    arrays['depth'][2, 2], arrays['depth'][3, 3] = np.inf, -np.inf
    frame = load_frame(write(tmp_path, arrays, 'inf.npz'))  # an invalid pixel, as NaN and 0
    assert frame.depth_m[2, 2] == 0.0 and frame.depth_m[3, 3] == 0.0
    assert np.isfinite(frame.depth_m).all()
    arrays = good_arrays()
    arrays['K'][0, 2] = np.nan
    assert_frame_error(write(tmp_path, arrays, 'nan_k.npz'), 'finite')


def test_nan_depth_means_invalid(tmp_path: Path) -> None:
    arrays = good_arrays()
    arrays['depth'][1, :] = np.nan
    arrays['depth'][2, 0] = -0.5
    frame = load_frame(write(tmp_path, arrays))
    assert np.all(frame.depth_m[1] == 0.0) and frame.depth_m[2, 0] == 0.0
    assert np.isfinite(frame.depth_m).all()


@pytest.mark.parametrize('fill', [0.0, np.nan])
def test_depth_without_valid_pixel(tmp_path: Path, fill: float) -> None:
    arrays = good_arrays()
    arrays['depth'] = np.full((H, W), fill, np.float32)
    assert_frame_error(write(tmp_path, arrays), 'no valid pixel')


@pytest.mark.parametrize('K', [
    np.zeros((3, 3)),
    np.array([[50.0, 0, 3.5], [0, -50.0, 2.5], [0, 0, 1]]),
    np.array([[50.0, 50.0, 3.5], [50.0, 50.0, 2.5], [0, 0, 1]]),
])
def test_singular_intrinsics(tmp_path: Path, K: np.ndarray) -> None:
    arrays = good_arrays()
    arrays['K'] = K
    assert_frame_error(write(tmp_path, arrays), 'singular or has non-positive focal')


@pytest.mark.parametrize(('scale', 'match'), [
    (0.0, 'positive and finite'), (np.nan, 'positive and finite'),
    (np.array([0.001, 0.002]), 'depth_scale must be one number'),
])
def test_bad_depth_scale(tmp_path: Path, scale: float | np.ndarray, match: str) -> None:
    arrays = good_arrays()
    arrays['depth'] = np.full((H, W), 800, np.uint16)
    arrays['depth_scale'] = np.asarray(scale)
    assert_frame_error(write(tmp_path, arrays), match)


def test_truncated_file(tmp_path: Path) -> None:
    good = write(tmp_path, good_arrays(), 'good.npz')
    truncated = tmp_path / 'truncated.npz'
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    assert_frame_error(truncated, 'not a readable .npz file')


def test_corrupt_compressed_member(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    arrays = good_arrays()
    arrays['rgb'] = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
    arrays['depth'] = rng.uniform(0.5, 1.0, (120, 160)).astype(np.float32)
    del arrays['labels'], arrays['objects'], arrays['normals']
    good = tmp_path / 'good.npz'
    np.savez_compressed(good, **arrays)
    data = bytearray(good.read_bytes())
    for i in range(200, 2000):  # flip bits inside the first member's deflate stream
        data[i] ^= 0x5A
    corrupt = tmp_path / 'corrupt.npz'
    corrupt.write_bytes(bytes(data))
    assert_frame_error(corrupt, 'not a readable .npz file')


def test_not_an_npz_archive(tmp_path: Path) -> None:
    bare = tmp_path / 'bare.npz'
    with bare.open('wb') as handle:
        np.save(handle, np.zeros((H, W), np.float32))
    assert_frame_error(bare, 'single array, not a frame .npz archive')
    text = tmp_path / 'text.npz'
    text.write_text('hello')
    assert_frame_error(text, 'not a readable .npz file')


def test_missing_file(tmp_path: Path) -> None:
    assert_frame_error(tmp_path / 'absent.npz', 'no such file')


def test_save_load_round_trip(tmp_path: Path) -> None:
    arrays = good_arrays()
    frame = frame_from_arrays(arrays, 'original')
    path = save_frame(tmp_path / 'sub' / 'frame.npz', frame)
    loaded = load_frame(path)
    for key in ('rgb', 'depth_m', 'K', 'labels', 'objects', 'normals'):
        np.testing.assert_array_equal(getattr(loaded, key), getattr(frame, key), err_msg=key)
    assert loaded.depth_m.dtype == np.float32 and loaded.labels.dtype == np.int32
    assert loaded.name == str(path)


def test_uint16_depth_with_scale_round_trip(tmp_path: Path) -> None:
    raw = np.arange(H * W, dtype=np.uint16).reshape(H, W) * 37  # millimetres, 0 at [0, 0]
    arrays = {'rgb': np.zeros((H, W, 3), np.uint8), 'depth': raw,
              'depth_scale': np.asarray(0.001), 'K': K_GOOD}
    frame = load_frame(write(tmp_path, arrays, 'mm.npz'))
    expected = raw.astype(np.float32) * np.float32(0.001)
    np.testing.assert_array_equal(frame.depth_m, expected)
    np.testing.assert_allclose(frame.depth_m, raw / 1000.0, rtol=1e-6)
    assert frame.depth_m.dtype == np.float32 and frame.depth_m[0, 0] == 0.0
    assert frame.labels is None and frame.objects is None and frame.normals is None
    again = load_frame(save_frame(tmp_path / 'metres.npz', frame, compress=False))
    np.testing.assert_array_equal(again.depth_m, expected)


def test_save_frame_returns_the_file_it_wrote(tmp_path: Path) -> None:
    frame = Frame(rgb=np.zeros((H, W, 3), np.uint8), depth_m=np.ones((H, W), np.float32),
                  K=K_GOOD)
    path = save_frame(tmp_path / 'no_suffix', frame)
    assert path == tmp_path / 'no_suffix.npz' and path.is_file()
    np.testing.assert_array_equal(load_frame(path).depth_m, frame.depth_m)
