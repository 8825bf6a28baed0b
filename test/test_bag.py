"""rosbag2 reading and writing in both storages, without ROS (moransac_core.io.bag)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers import analytic_frame

from moransac_core.io.bag import (
    STORAGES,
    BagError,
    BagWriter,
    RgbdTopics,
    image_message,
    open_bag,
    typestore,
    write_rgbd_bag,
)


@pytest.mark.parametrize('storage', STORAGES)
def test_rgbd_bag_round_trip(tmp_path: Path, storage: str) -> None:
    frame = analytic_frame(height=30, width=40)
    path = tmp_path / 'bag'
    assert write_rgbd_bag(path, [frame, frame], storage=storage, period_s=0.5) == 2
    topics = RgbdTopics()
    with open_bag(path) as bag:
        assert set(bag.topics) == {topics.color, topics.depth, topics.camera_info}
        assert all(t.count == 2 and t.reliable for t in bag.topics.values())
        assert bag.end_ns - bag.start_ns in (500_000_000, 500_000_001)
        messages = list(bag.messages())
        later = list(bag.messages([topics.depth], start_offset_ns=250_000_000))
    assert [m.timestamp_ns for m in messages] == sorted(m.timestamp_ns for m in messages)
    assert len(messages) == 6 and len(later) == 1
    depth = typestore().deserialize_cdr(later[0].data, later[0].msgtype)
    assert depth.encoding == '16UC1' and depth.step == 80
    mm = depth.data.view('<u2').reshape(30, 40)
    assert np.array_equal(mm, np.round(frame.depth_m * 1000).astype(np.uint16))
    assert depth.header.frame_id == topics.frame_id
    assert later[0].timestamp_ns == bag.start_ns + 500_000_000
    info = typestore().deserialize_cdr(messages[0].data, messages[0].msgtype)
    assert np.array_equal(info.k.reshape(3, 3), frame.K)


def test_invalid_depth_pixels_are_written_as_zero(tmp_path: Path) -> None:
    import dataclasses

    frame = analytic_frame(height=30, width=40)
    depth = frame.depth_m.copy()
    depth[0, :4] = [np.inf, -np.inf, np.nan, -0.5]
    write_rgbd_bag(tmp_path / 'bag', [dataclasses.replace(frame, depth_m=depth)])
    with open_bag(tmp_path / 'bag') as bag:
        message = next(iter(bag.messages([RgbdTopics().depth])))
    mm = typestore().deserialize_cdr(message.data, message.msgtype).data.view('<u2')
    assert mm.reshape(30, 40)[0, :4].tolist() == [0, 0, 0, 0]
    assert np.array_equal(mm.reshape(30, 40)[1:], np.round(depth[1:] * 1000).astype(np.uint16))


def test_recorded_qos_is_read(tmp_path: Path) -> None:
    path = tmp_path / 'qos'
    with BagWriter(path, 'mcap') as writer:
        writer.add_topic('/fast', 'sensor_msgs/msg/Image', reliable=False)
        writer.write('/fast', 5, image_message(np.zeros((2, 2, 3), np.uint8), 'rgb8', 5, 'c'))
    with open_bag(path) as bag:
        assert bag.topics['/fast'].reliable is False
        assert bag.topics['/fast'].transient_local is False


def test_missing_and_corrupt_bags_raise_one_line(tmp_path: Path) -> None:
    with pytest.raises(BagError, match='no such bag'):
        open_bag(tmp_path / 'nothing')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match=r'no metadata\.yaml'):
        open_bag(tmp_path / 'empty')
    broken = tmp_path / 'broken'
    broken.mkdir()
    (broken / 'metadata.yaml').write_text('rosbag2_bagfile_information: [not, a, mapping]\n')
    with pytest.raises(BagError, match='unreadable bag') as info:
        open_bag(broken)
    assert '\n' not in str(info.value)


@pytest.mark.parametrize('storage', STORAGES)
def test_truncated_storage_file_is_a_bag_error(tmp_path: Path, storage: str) -> None:
    path = tmp_path / 'bag'
    write_rgbd_bag(path, [analytic_frame(30, 40)] * 3, storage=storage)
    data = next(p for p in path.iterdir() if p.suffix in ('.db3', '.mcap'))
    data.write_bytes(data.read_bytes()[: data.stat().st_size // 3])
    with pytest.raises(BagError, match=r'(corrupt|unreadable) bag'), open_bag(path) as bag:
        list(bag.messages())


def test_unknown_storage_is_refused(tmp_path: Path) -> None:
    with pytest.raises(BagError, match='storage must be one of'):
        BagWriter(tmp_path / 'x', 'rosbag1')


def test_relative_topics_are_recorded_fully_qualified(tmp_path: Path) -> None:
    relative = RgbdTopics().relative()
    assert relative.color == 'camera/camera/color/image_raw'
    assert relative.frame_id == RgbdTopics().frame_id
    assert relative.absolute() == RgbdTopics() == RgbdTopics().absolute()
    write_rgbd_bag(tmp_path / 'bag', [analytic_frame(height=30, width=40)], topics=relative)
    with open_bag(tmp_path / 'bag') as bag:
        assert set(bag.topics) == {'/camera/camera/color/image_raw',
                                   '/camera/camera/aligned_depth_to_color/image_raw',
                                   '/camera/camera/color/camera_info'}
