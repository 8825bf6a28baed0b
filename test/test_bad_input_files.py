"""
Bad files at the core boundaries the older suites leave out: frame ``.npz`` edge cases, bags,
training YAML, ``config/robot.yaml``, grasp candidate files. Each raises its one-line error
naming the file (see docs/BAD_INPUT.md).
"""

from __future__ import annotations

import io
import shutil
import sqlite3
import zipfile
from pathlib import Path

import numpy as np
import pytest
from helpers import analytic_frame

from moransac_core.errors import ConfigError, FrameError
from moransac_core.io.bag import BagError, BagWriter, open_bag, write_rgbd_bag
from moransac_core.io.frames import Frame, frame_from_arrays, load_frame, validate_frame

H, W = 4, 5
K = np.array([[50.0, 0, 2], [0, 50.0, 2], [0, 0, 1]])


def arrays(**changes: np.ndarray) -> dict[str, np.ndarray]:
    base = {'rgb': np.zeros((H, W, 3), np.uint8), 'depth': np.ones((H, W), np.float32),
            'K': K.copy()}
    base.update(changes)
    return base


def one_line(exc: pytest.ExceptionInfo, *names: str) -> str:
    message = str(exc.value)
    assert '\n' not in message, message
    for name in names:
        assert name in message, message
    return message


# --------------------------------------------------------------------------- frames


@pytest.mark.parametrize('changes, match', [
    ({'normals': np.full((H, W, 3), 'a')}, 'normals must be numeric'),
    ({'normals': np.ones((H, W, 3), np.complex64)}, 'normals must be numeric, got complex'),
    ({'K': K.astype(np.complex128)}, 'K must be a numeric .*complex'),
    ({'depth': np.full((H, W), 60000, np.uint16), 'depth_scale': np.asarray(1e38)},
     'overflows float32'),
    ({'depth': np.full((H, W), 1e300)}, 'beyond float32'),
    ({'depth': np.full((H, W), 3e38, np.float32)}, 'beyond 1000 m'),
    ({'depth': np.full((H, W), 5000, np.uint16), 'depth_scale': np.asarray(1.0)},
     r'wrong units or depth_scale\?'),
    ({'labels': np.full((H, W), 2**40)}, 'labels values must fit int32'),
    ({'objects': np.full((H, W), -2**40)}, 'objects values must fit int32'),
])
def test_frame_arrays_rejected_with_one_line(changes: dict, match: str) -> None:
    with pytest.raises(FrameError, match=match) as caught:
        frame_from_arrays(arrays(**changes), 'f.npz')
    assert one_line(caught, 'f.npz').startswith('f.npz: ')


def test_negative_integer_depth_is_invalid_not_negative_metres() -> None:
    depth = np.full((H, W), 700, np.int16)
    depth[0, :] = -5
    frame = frame_from_arrays(arrays(depth=depth, depth_scale=np.asarray(0.001)), 'f')
    assert (frame.depth_m[0] == 0).all() and (frame.depth_m[1:] > 0.69).all()


def test_validate_frame_counts_infinite_depth_as_invalid() -> None:
    depth = np.ones((H, W), np.float32)
    depth[1, 1] = np.inf  # an invalid pixel, as NaN: the frame is accepted
    validate_frame(Frame(rgb=np.zeros((H, W, 3), np.uint8), depth_m=depth, K=K, name='m'))
    with pytest.raises(FrameError, match='no valid pixel'):
        validate_frame(Frame(rgb=np.zeros((H, W, 3), np.uint8),
                             depth_m=np.full((H, W), np.inf, np.float32), K=K, name='m'))


def test_directory_is_named_as_such(tmp_path: Path) -> None:
    folder = tmp_path / 'frames.npz'
    folder.mkdir()
    with pytest.raises(FrameError, match='is a directory') as caught:
        load_frame(folder)
    one_line(caught, str(folder))


def _npz(path: Path, members: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, 'w') as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return path


def _npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def test_member_claiming_an_enormous_shape(tmp_path: Path) -> None:
    header = _npy(np.zeros((H, W), np.float32)).replace(b"'shape': (4, 5)",
                                                        b"'shape': (99999999, 99999)")
    path = _npz(tmp_path / 'huge.npz', {'rgb.npy': header, 'depth.npy': header, 'K.npy': header})
    with pytest.raises(FrameError, match=r'too large|not a readable') as caught:
        load_frame(path)
    one_line(caught, str(path))


def test_unparsable_member_header_is_one_line(tmp_path: Path) -> None:
    bad = _npy(np.zeros((H, W), np.float32)).replace(b"'descr': '<f4'", b"'descr': 'zz'")
    path = _npz(tmp_path / 'descr.npz', {'rgb.npy': bad})
    with pytest.raises(FrameError, match=r'not a readable \.npz file') as caught:
        load_frame(path)
    one_line(caught, str(path))


def test_pickled_object_member_is_refused(tmp_path: Path) -> None:
    path = tmp_path / 'object.npz'
    np.savez(path, **arrays(), extra=np.array([{'code': 1}], dtype=object))
    with pytest.raises(FrameError, match=r'object \(pickled\) array, which is never loaded'
                       ) as caught:
        load_frame(path)
    one_line(caught, str(path))


def test_a_pickle_file_is_not_a_frame(tmp_path: Path) -> None:
    import pickle

    path = tmp_path / 'pickle.npz'
    path.write_bytes(pickle.dumps(arrays()))
    with pytest.raises(FrameError, match=r'not a readable \.npz file') as caught:
        load_frame(path)
    one_line(caught, str(path))


def test_members_that_are_not_npy_arrays(tmp_path: Path) -> None:
    path = _npz(tmp_path / 'text.npz', {'rgb.npy': b'hello', 'depth.npy': b'x', 'K.npy': b'y'})
    with pytest.raises(FrameError) as caught:
        load_frame(path)
    one_line(caught, str(path))


# --------------------------------------------------------------------------- bags


@pytest.fixture(scope='module')
def good_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp('bags')
    bags = {}
    for storage in ('sqlite3', 'mcap'):
        bags[storage] = root / storage
        write_rgbd_bag(bags[storage], [analytic_frame(20, 30)] * 2, storage=storage)
    return bags


def _copy(good: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(good, tmp_path / 'bag'))


def _storage_file(bag: Path) -> Path:
    return next(p for p in bag.iterdir() if p.suffix in ('.db3', '.mcap'))


@pytest.mark.parametrize('metadata, match', [
    ('', 'Invalid bag metadata'),
    ('- 1\n- 2\n', 'Invalid bag metadata'),
    ('foo: 1\n', 'metadata key is missing'),
    ('a: [\n', 'Could not load YAML'),
    (bytes(range(256)), 'codec'),
])
def test_corrupt_metadata(good_bags: dict, tmp_path: Path, metadata: str | bytes,
                          match: str) -> None:
    bag = _copy(good_bags['sqlite3'], tmp_path)
    target = bag / 'metadata.yaml'
    target.write_bytes(metadata) if isinstance(metadata, bytes) else target.write_text(metadata)
    with pytest.raises(BagError, match='unreadable bag') as caught:
        open_bag(bag)
    assert match in one_line(caught, str(bag))


@pytest.mark.parametrize('edit, match', [
    (lambda text: text.replace('version: 9', 'version: 99', 1)
     .replace('version: 8', 'version: 99', 1), 'not supported'),
    (lambda text: text.replace('serialization_format: cdr', 'serialization_format: json'),
     'not supported'),
])
def test_metadata_with_unsupported_values(good_bags: dict, tmp_path: Path, edit,
                                          match: str) -> None:
    bag = _copy(good_bags['sqlite3'], tmp_path)
    text = (bag / 'metadata.yaml').read_text()
    (bag / 'metadata.yaml').write_text(edit(text))
    with pytest.raises(BagError, match=match) as caught:
        open_bag(bag)
    one_line(caught, str(bag))


@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
@pytest.mark.parametrize('damage, match', [
    ('delete', 'files are missing'),
    ('garbage', 'unreadable bag'),
    ('empty', 'unreadable bag'),
    ('directory', 'unreadable bag'),
])
def test_storage_file_missing_or_garbage(good_bags: dict, tmp_path: Path, storage: str,
                                         damage: str, match: str) -> None:
    bag = _copy(good_bags[storage], tmp_path)
    data = _storage_file(bag)
    if damage == 'delete':
        data.unlink()
    elif damage == 'garbage':
        data.write_bytes(b'\x00' * 5000)
    elif damage == 'empty':
        data.write_bytes(b'')
    else:
        data.unlink()
        data.mkdir()
    with pytest.raises(BagError, match=match) as caught, open_bag(bag) as reader:
        list(reader.messages())
    one_line(caught, str(bag))


def test_a_file_is_not_a_bag(tmp_path: Path) -> None:
    path = tmp_path / 'bag.db3'
    path.write_text('x')
    with pytest.raises(BagError, match=r'not a rosbag2 folder') as caught:
        open_bag(path)
    one_line(caught, str(path))


def test_unknown_message_type_is_listed_not_fatal(good_bags: dict, tmp_path: Path) -> None:
    # A type this machine has no definition of: the reader lists it and yields its raw
    # bytes; replay warns "not replaying" and plays the rest (message_class below).
    bag = _copy(good_bags['sqlite3'], tmp_path)
    connection = sqlite3.connect(_storage_file(bag))
    connection.execute("update topics set type = 'foo_msgs/msg/Bar' where type like '%Info'")
    connection.commit()
    connection.close()
    text = (bag / 'metadata.yaml').read_text()
    (bag / 'metadata.yaml').write_text(text.replace('sensor_msgs/msg/CameraInfo',
                                                    'foo_msgs/msg/Bar'))
    with open_bag(bag) as reader:
        assert 'foo_msgs/msg/Bar' in {t.msgtype for t in reader.topics.values()}
        assert len(list(reader.messages())) == 6


def test_garbage_message_payloads_are_read_as_bytes(good_bags: dict, tmp_path: Path) -> None:
    # The reader does not decode; replay republishes the bytes and rclpy subscribers drop
    # what they cannot deserialise.
    bag = _copy(good_bags['sqlite3'], tmp_path)
    connection = sqlite3.connect(_storage_file(bag))
    connection.execute("update messages set data = x'00'")
    connection.commit()
    connection.close()
    with open_bag(bag) as reader:
        assert [m.data for m in reader.messages()] == [b'\x00'] * 6


def test_writer_refuses_unknown_types_and_topics(tmp_path: Path) -> None:
    with BagWriter(tmp_path / 'bag', 'mcap') as writer:
        with pytest.raises(BagError, match='cannot add topic /x of type foo_msgs/msg/Bar') as c:
            writer.add_topic('/x', 'foo_msgs/msg/Bar')
        one_line(c, str(tmp_path / 'bag'))
        with pytest.raises(BagError, match='was not added'):
            writer.write_raw('/never', 1, b'\x00\x01\x00\x00')


def test_replay_refuses_type_names_it_cannot_import() -> None:
    pytest.importorskip('rclpy')
    from moransac_ros.replay import message_class

    assert message_class('sensor_msgs/msg/Image').__name__ == 'Image'
    for msgtype, match in [('', 'not a pkg/msg/Name'), ('garbage', 'not a pkg/msg/Name'),
                           ('foo_msgs/msg/Bar', 'not installed'),
                           ('sensor_msgs/msg/__name__', 'not a ROS message'),
                           ('std_srvs/srv/Trigger', 'not a pkg/msg/Name')]:
        with pytest.raises(ConfigError, match=match):
            message_class(msgtype)


# --------------------------------------------------------------------------- configs


def test_training_yaml_that_is_not_text(tmp_path: Path) -> None:
    from moransac_core.training.config import load_train_config

    path = tmp_path / 'binary.yaml'
    path.write_bytes(bytes(range(256)))
    with pytest.raises(ConfigError, match='not a text') as caught:
        load_train_config(path)
    one_line(caught, str(path))


@pytest.mark.parametrize('text, match', [
    ('- 1\n- 2\n', 'train must be a mapping'),
    ('a: [\n', 'not valid YAML'),
    ('data: {sources: 5}', 'sources'),
    ('optim: {lr: fast}', 'lr'),
    ('seed: 1208925819614629174706176', 'seed'),
    ('max_steps: 1.5', 'max_steps'),
    ('model: {centroids: [512, x]}', 'centroids'),
])
def test_training_yaml_values(tmp_path: Path, text: str, match: str) -> None:
    from moransac_core.training.config import load_train_config

    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError, match=match) as caught:
        load_train_config(path)
    one_line(caught, str(path))


def test_training_config_directory(tmp_path: Path) -> None:
    from moransac_core.training.config import load_train_config

    with pytest.raises(ConfigError, match='cannot read the training config') as caught:
        load_train_config(tmp_path)
    one_line(caught, str(tmp_path))


@pytest.mark.parametrize('text, match', [
    (b'- 1\n', 'expected grasp_planner'),
    (b'', 'expected grasp_planner'),
    (b'other: {ros__parameters: {}}\n', 'expected grasp_planner'),
    (b'grasp_planner: {ros__parameters: {robot: {ip: [1, 2]}}}\n', 'RobotConfig.ip'),
])
def test_robot_yaml_rejected_with_one_line(tmp_path: Path, text: bytes, match: str) -> None:
    from moransac_core.robot import load_robot_config

    path = tmp_path / 'robot.yaml'
    path.write_bytes(text)
    with pytest.raises(ConfigError, match=match) as caught:
        load_robot_config(path)
    one_line(caught, str(path))


def test_robot_yaml_that_is_not_text(tmp_path: Path) -> None:
    from moransac_core.robot import load_robot_config

    path = tmp_path / 'robot.yaml'
    path.write_bytes(bytes(range(256)))
    with pytest.raises(ConfigError, match=str(path)):
        load_robot_config(path)


# --------------------------------------------------------------------------- candidates


def test_candidate_file_with_bad_values(tmp_path: Path) -> None:
    from moransac_core.grasp import CandidateFileError, GraspCandidates

    path = tmp_path / 'c.npz'
    np.savez(path, score=np.array([np.nan]), point=np.zeros((1, 3)),
             approach=np.array([[0, 0, 1.0]]), cluster=np.array([1]))
    with pytest.raises(CandidateFileError, match='non-finite') as caught:
        GraspCandidates.load(path)
    one_line(caught, str(path))
    np.savez(path, score=np.array(['a']), point=np.zeros((1, 3)),
             approach=np.array([[0, 0, 1.0]]), cluster=np.array([1]))
    with pytest.raises(CandidateFileError):
        GraspCandidates.load(path)


def _truncated(path: Path) -> None:
    np.savez(path, score=np.ones(50), point=np.zeros((50, 3)), approach=np.zeros((50, 3)),
             cluster=np.ones(50, int))
    path.write_bytes(path.read_bytes()[:300])


def _bare_npy(path: Path) -> None:
    with path.open('wb') as handle:
        np.save(handle, np.zeros(3))


@pytest.mark.parametrize('damage', [_truncated, _bare_npy])
def test_candidate_file_truncated_or_bare(tmp_path: Path, damage) -> None:
    from moransac_core.grasp import CandidateFileError, GraspCandidates

    path = tmp_path / 'c.npz'
    damage(path)
    with pytest.raises(CandidateFileError, match=str(path)):
        GraspCandidates.load(path)
