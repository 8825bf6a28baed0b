"""
rosbag2 directories (sqlite3 and mcap storage) read and written with ``rosbags``, no ROS needed.

* :func:`open_bag` gives a :class:`BagReader`: the topics with their recorded type and QoS,
  and a streaming generator of raw CDR messages in time order (what ``replay`` republishes).
* :class:`BagWriter` writes messages built with the Jazzy typestore (:func:`typestore`).
* :func:`write_rgbd_bag` turns RGB-D frames into a RealSense-like bag: colour ``rgb8``,
  aligned depth ``16UC1`` millimetres and ``CameraInfo`` on :class:`RgbdTopics`' names.

Every failure to read a bag (missing folder, no or broken ``metadata.yaml``, corrupt storage
file) raises :class:`BagError` with one line naming the bag.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from moransac_core.errors import MoransacError
from moransac_core.geometry.cloud import valid_depth_mask
from moransac_core.io.frames import Frame

__all__ = [
    'STORAGES',
    'BagError',
    'BagMessage',
    'BagReader',
    'BagTopic',
    'BagWriter',
    'RgbdTopics',
    'camera_info_message',
    'header',
    'image_message',
    'open_bag',
    'typestore',
    'write_rgbd_bag',
]

STORAGES = ('sqlite3', 'mcap')
"""The rosbag2 storage plugins :class:`BagWriter` writes (the reader takes both too)."""

DEPTH_MM_PER_M = 1000.0


class BagError(MoransacError):
    """A bag is missing, unreadable or corrupt, or cannot be written."""


@dataclass(frozen=True)
class RgbdTopics:
    """
    The topics of an RGB-D camera; defaults are the RealSense driver's names on Jazzy.

    The defaults are fully qualified, as ``ros2 bag record`` stores them and as a
    un-namespaced camera publishes them; :meth:`relative` gives the names a node subscribes
    to, so that its namespace (``-r __ns:=/robot1``) and ``-r`` remaps apply.
    """

    color: str = '/camera/camera/color/image_raw'
    depth: str = '/camera/camera/aligned_depth_to_color/image_raw'
    camera_info: str = '/camera/camera/color/camera_info'
    frame_id: str = 'camera_color_optical_frame'

    def relative(self) -> RgbdTopics:
        """Return the same names without the leading ``/`` (resolved in a node's namespace)."""
        return RgbdTopics(self.color.lstrip('/'), self.depth.lstrip('/'),
                          self.camera_info.lstrip('/'), self.frame_id)

    def absolute(self) -> RgbdTopics:
        """
        Return the same names with a leading ``/``.

        As a bag records an un-namespaced camera.
        """
        return RgbdTopics(*(f'/{name.lstrip("/")}' for name in  # type: ignore[call-arg]
                            (self.color, self.depth, self.camera_info)), self.frame_id)


@dataclass(frozen=True)
class BagTopic:
    """
    One topic of a bag.

    Attributes
    ----------
    name : topic name.
    msgtype : ROS type name, e.g. ``sensor_msgs/msg/Image``.
    count : messages recorded.
    reliable : False when a recorded publisher offered best-effort, else True.
    transient_local : True when a recorded publisher offered transient-local durability.

    """

    name: str
    msgtype: str
    count: int
    reliable: bool = True
    transient_local: bool = False


@dataclass(frozen=True)
class BagMessage:
    """A recorded message: raw CDR ``data`` (with its encapsulation header) and its time."""

    topic: str
    msgtype: str
    timestamp_ns: int
    data: bytes


def _read_errors() -> tuple[type[BaseException], ...]:
    from rosbags.rosbag2 import ReaderError

    return (ReaderError, OSError, sqlite3.Error, ValueError, KeyError, IndexError, TypeError,
            AssertionError)


class BagReader:
    """
    An open rosbag2 directory; use as a context manager (see :func:`open_bag`).

    Attributes
    ----------
    path : the bag folder.
    topics : name -> :class:`BagTopic`, in the order of the bag's connections.
    start_ns, end_ns : time of the first and last message (bag clock, ns).

    """

    def __init__(self, path: str | Path) -> None:
        from rosbags.rosbag2 import Reader

        self.path = Path(path)
        if not self.path.exists():
            raise BagError(f'{self.path}: no such bag')
        if not self.path.is_dir() or not (self.path / 'metadata.yaml').is_file():
            raise BagError(f'{self.path}: not a rosbag2 folder (no metadata.yaml)')
        try:
            self._reader = Reader(self.path)
            self._reader.open()
        except _read_errors() as exc:
            raise BagError(f'{self.path}: unreadable bag ({_first_line(exc)})') from exc
        self.topics: dict[str, BagTopic] = {}
        for connection in self._reader.connections:
            known = self.topics.get(connection.topic)
            profiles = getattr(connection.ext, 'offered_qos_profiles', [])
            topic = BagTopic(
                connection.topic, connection.msgtype,
                connection.msgcount + (known.count if known else 0),
                reliable=all(_is_reliable(p) for p in profiles),
                transient_local=any(_is_transient_local(p) for p in profiles))
            self.topics[connection.topic] = topic
        self.start_ns = int(self._reader.start_time) if self._reader.message_count else 0
        self.end_ns = int(self._reader.end_time) if self._reader.message_count else 0

    def messages(
        self, topics: Iterable[str] | None = None, start_offset_ns: int = 0,
    ) -> Iterator[BagMessage]:
        """
        Yield the messages of ``topics`` (None: all) in time order.

        Messages recorded before ``start_ns + start_offset_ns`` are skipped. A corrupt
        storage file raises :class:`BagError` when it is reached.
        """
        wanted = None if topics is None else set(topics)
        connections = [c for c in self._reader.connections
                       if wanted is None or c.topic in wanted]
        if not connections:
            return
        start = self.start_ns + start_offset_ns if start_offset_ns > 0 else None
        try:
            for connection, timestamp, data in self._reader.messages(connections, start=start):
                yield BagMessage(connection.topic, connection.msgtype, int(timestamp),
                                 bytes(data))
        except _read_errors() as exc:
            raise BagError(f'{self.path}: corrupt bag ({_first_line(exc)})') from exc

    def close(self) -> None:
        """Close the storage files."""
        if self._reader.is_open:
            self._reader.close()

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.close()


def open_bag(path: str | Path) -> BagReader:
    """Open the rosbag2 folder ``path`` (sqlite3 or mcap); raises :class:`BagError`."""
    return BagReader(path)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0]


def _is_reliable(profile: Any) -> bool:
    from rosbags.interfaces import QosReliability

    return bool(profile.reliability != QosReliability.BEST_EFFORT)


def _is_transient_local(profile: Any) -> bool:
    from rosbags.interfaces import QosDurability

    return bool(profile.durability == QosDurability.TRANSIENT_LOCAL)


@cache
def typestore() -> Any:
    """
    Return the ROS 2 Jazzy message types of ``rosbags``.

    Build messages with ``.types[name]``.
    """
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


class BagWriter:
    """
    Write a new rosbag2 folder; use as a context manager.

    ``storage`` is one of :data:`STORAGES`. Topics are added on first write; messages are
    typestore objects (:meth:`write`) or raw CDR (:meth:`write_raw`).
    """

    def __init__(self, path: str | Path, storage: str = 'sqlite3') -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

        if storage not in STORAGES:
            raise BagError(f'storage must be one of {STORAGES}, got {storage!r}')
        self.path = Path(path)
        plugin = StoragePlugin.SQLITE3 if storage == 'sqlite3' else StoragePlugin.MCAP
        try:
            self._writer = Writer(self.path, version=Writer.VERSION_LATEST,
                                  storage_plugin=plugin)
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise BagError(f'{self.path}: cannot write bag ({_first_line(exc)})') from exc
        self._connections: dict[str, Any] = {}

    def add_topic(self, topic: str, msgtype: str, *, reliable: bool = True) -> None:
        """Register ``topic`` with its type and the QoS its recorded publisher offered."""
        from rosbags.interfaces import (
            Qos,
            QosDurability,
            QosHistory,
            QosLiveliness,
            QosReliability,
            QosTime,
        )
        from rosbags.rosbag2 import WriterError
        from rosbags.typesys import TypesysError

        never = QosTime(0x7FFFFFFF, 0xFFFFFFFF)
        qos = Qos(QosHistory.KEEP_LAST, 10,
                  QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
                  QosDurability.VOLATILE, never, never, QosLiveliness.AUTOMATIC, never, False)
        try:
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=typestore(), offered_qos_profiles=[qos])
        except (TypesysError, WriterError) as exc:
            raise BagError(f'{self.path}: cannot add topic {topic} of type {msgtype} '
                           f'({_first_line(exc)})') from exc

    def write(self, topic: str, timestamp_ns: int, message: Any) -> None:
        """Serialise a typestore ``message`` and write it on ``topic``."""
        msgtype = message.__msgtype__
        if topic not in self._connections:
            self.add_topic(topic, msgtype)
        self.write_raw(topic, timestamp_ns, bytes(typestore().serialize_cdr(message, msgtype)))

    def write_raw(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Write raw CDR ``data`` on an added ``topic``."""
        if topic not in self._connections:
            raise BagError(f'{self.path}: topic {topic} was not added before write_raw')
        self._writer.write(self._connections[topic], int(timestamp_ns), data)

    def close(self) -> None:
        """Finish the bag (writes ``metadata.yaml``)."""
        self._writer.close()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.close()


# --------------------------------------------------------------------------- RGB-D messages


def header(stamp_ns: int, frame_id: str) -> Any:
    """Build a typestore ``std_msgs/msg/Header``."""
    types = typestore().types
    stamp = types['builtin_interfaces/msg/Time'](sec=int(stamp_ns // 1_000_000_000),
                                                 nanosec=int(stamp_ns % 1_000_000_000))
    return types['std_msgs/msg/Header'](stamp=stamp, frame_id=frame_id)


def image_message(array: np.ndarray, encoding: str, stamp_ns: int, frame_id: str) -> Any:
    """
    Build a typestore ``sensor_msgs/msg/Image``.

    A typestore ``sensor_msgs/msg/Image`` of a C-contiguous little-endian (H, W[, C]) array.
    """
    array = np.ascontiguousarray(array)
    height, width = array.shape[:2]
    return typestore().types['sensor_msgs/msg/Image'](
        header=header(stamp_ns, frame_id), height=height, width=width, encoding=encoding,
        is_bigendian=0, step=array.strides[0], data=array.view(np.uint8).reshape(-1))


def camera_info_message(K: np.ndarray, shape: tuple[int, int], stamp_ns: int,
                        frame_id: str) -> Any:
    """Build a typestore ``sensor_msgs/msg/CameraInfo``: pinhole ``K`` (3, 3), no distortion."""
    types = typestore().types
    K = np.asarray(K, np.float64)
    P = np.zeros((3, 4))
    P[:, :3] = K
    return types['sensor_msgs/msg/CameraInfo'](
        header=header(stamp_ns, frame_id), height=shape[0], width=shape[1],
        distortion_model='plumb_bob', d=np.zeros(5), k=K.reshape(-1), r=np.eye(3).reshape(-1),
        p=P.reshape(-1), binning_x=0, binning_y=0,
        roi=types['sensor_msgs/msg/RegionOfInterest'](x_offset=0, y_offset=0, height=0,
                                                      width=0, do_rectify=False))


def write_rgbd_bag(
    path: str | Path,
    frames: Iterable[Frame],
    *,
    storage: str = 'sqlite3',
    period_s: float = 1.0,
    start_ns: int = 1_700_000_000_000_000_000,
    topics: RgbdTopics = RgbdTopics(),
) -> int:
    """
    Write ``frames`` as a RealSense-like bag, one frame every ``period_s``.

    Per frame, with one stamp: camera_info, colour (``rgb8``) and aligned depth (``16UC1``,
    millimetres, 0 = invalid). Relative ``topics`` are recorded fully qualified, as
    ``ros2 bag record`` does. Returns the number of frames written.
    """
    topics = topics.absolute()
    count = 0
    with BagWriter(path, storage) as writer:
        for index, frame in enumerate(frames):
            stamp = start_ns + round(index * period_s * 1e9)
            depth = np.where(valid_depth_mask(frame.depth_m), frame.depth_m, 0.0)
            depth_mm = np.round(depth * DEPTH_MM_PER_M)
            depth_mm = np.clip(depth_mm, 0, np.iinfo(np.uint16).max).astype('<u2')
            writer.write(topics.camera_info, stamp,
                         camera_info_message(frame.K, frame.shape, stamp, topics.frame_id))
            writer.write(topics.color, stamp,
                         image_message(frame.rgb, 'rgb8', stamp, topics.frame_id))
            writer.write(topics.depth, stamp,
                         image_message(depth_mm, '16UC1', stamp, topics.frame_id))
            count += 1
    return count
