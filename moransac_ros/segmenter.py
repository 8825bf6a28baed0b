"""
The ``segmenter`` node (``ros2 run moransac_ros segmenter``): RGB-D in, plane clusters out.

Every name is relative, so ``-r __ns:=/robot1`` and ``-r`` remaps apply. Subscribes to colour,
aligned depth and camera_info (:class:`RgbdTopics`' RealSense names without the leading ``/``:
``camera/camera/color/image_raw`` ...; with ``image_transport: compressed`` the colour comes
as a CompressedImage on ``<colour>/compressed``, with ``depth_image_transport:
compressedDepth`` the depth on ``<depth>/compressedDepth``, see
:mod:`moransac_ros.image_transport`), pairs colour and depth by stamp and hands the pair to a
worker thread through a latest-frame slot: callbacks never block, a frame still waiting when
the next one arrives is dropped and counted. The worker decodes and converts, calls
:func:`moransac_core.inference.frame.segment_frame` and publishes ``moransac/labels`` (Image
``32SC1``, the colour image's size, frame and stamp; 0 = unassigned or invalid depth),
``moransac/clusters`` (PointCloud2, every valid-depth pixel with its label, in pixel order)
and ``moransac/planes`` (MarkerArray). Every ``diagnostics_period_s`` it publishes its counts
(paired, segmented, dropped, malformed), the window's latency (receipt of the completing
image to the clouds published), the frames rejected lately (WARN / ERROR) and its resident
memory on ``/diagnostics`` (absolute, as the ROS convention has it;
:mod:`moransac_ros.diagnostics`). The first camera_info with distortion or a ``P`` unlike its
``K`` (the node back-projects with ``K``) is warned about once; on shutdown the markers are
cleared with a DELETEALL.
"""

from __future__ import annotations

import sys
import threading
import time
import traceback

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, PointCloud2
from std_msgs.msg import Header
from visualization_msgs.msg import Marker, MarkerArray

from moransac_core.errors import ConfigError, FrameError
from moransac_core.geometry.clusters import summarize_clusters
from moransac_core.inference.config import RUNTIMES
from moransac_core.inference.frame import PipelineConfig, segment_frame
from moransac_core.inference.merge import MergeConfig
from moransac_core.inference.methods import METHODS
from moransac_core.inference.pair_join import SWITCH, PairJoinConfig
from moransac_core.inference.precision import PRECISIONS
from moransac_core.inference.segmenter import PlaneSegmenter
from moransac_core.io.bag import RgbdTopics
from moransac_core.io.frames import Frame
from moransac_ros.conversions import (
    ConversionError,
    camera_info_warnings,
    label_image,
    labelled_cloud,
    rgbd_frame,
    stamp_to_ns,
)
from moransac_ros.diagnostics import PipelineStats, diagnostic_array
from moransac_ros.image_transport import (
    COLOR_TRANSPORTS,
    DEPTH_TRANSPORTS,
    decode_compressed,
    decode_compressed_depth,
    transport_topic,
)
from moransac_ros.markers import plane_markers
from moransac_ros.params import (
    ParamSpec,
    attribute_docs,
    dataclass_from_params,
    declare_parameters,
)
from moransac_ros.params import specs_from_dataclass as from_dataclass
from moransac_ros.qos import RELIABILITY, input_qos, output_qos
from moransac_ros.runner import run_node
from moransac_ros.sync import LatestSlot, StampPairer

__all__ = ['CLUSTERS_TOPIC', 'DIAGNOSTICS_TOPIC', 'LABELS_TOPIC', 'PLANES_TOPIC', 'SegmenterNode',
           'main', 'segmenter_specs']

CLUSTERS_TOPIC = 'moransac/clusters'
PLANES_TOPIC = 'moransac/planes'
LABELS_TOPIC = 'moransac/labels'
DIAGNOSTICS_TOPIC = '/diagnostics'
LOG_PERIOD_S = 5.0
CLEAR_ACK_S = 1.0
"""How long close() waits for the subscribers to take the DELETEALL that clears the markers."""
INFO_WAIT_S = 0.5
"""How long a frame paired before any camera_info waits for one before it is skipped."""
MERGE_FIELDS = ('graph_neighbours', 'max_gap_m', 'plane_distance_m', 'min_plane_fraction')
"""The merge thresholds the node exposes (MergeConfig's others keep their defaults)."""
PAIR_JOIN_FIELDS = ('join_probability', 'part_probability', 'max_union_sigmas')
"""The learned merge decision's thresholds the node exposes (the learned methods only)."""


def segmenter_specs() -> list[ParamSpec]:
    """Every parameter of the node; ``config/segmenter.yaml`` mirrors the defaults."""
    from moransac_core.inference.config import MORansacConfig

    learned = MORansacConfig()
    return [
        ParamSpec('method', 'mo-ransac', 'Segmentation method.', choices=METHODS,
                  read_only=True),
        ParamSpec('model_path', '', 'DPC checkpoint of mo-ransac / mo-ransac-depth; empty: '
                  'the weights shipped in moransac_core/weights.', read_only=True),
        ParamSpec('device', learned.device, attribute_docs(MORansacConfig)['device'],
                  read_only=True),
        ParamSpec('runtime', learned.runtime, attribute_docs(MORansacConfig)['runtime'],
                  choices=RUNTIMES, read_only=True),
        ParamSpec('precision', learned.precision, attribute_docs(MORansacConfig)['precision'],
                  choices=PRECISIONS, read_only=True),
        ParamSpec('reliability', 'reliable', 'Reliability of the camera subscriptions '
                  '(qos_overrides.<topic>.subscription.* take precedence).',
                  choices=tuple(RELIABILITY), read_only=True),
        ParamSpec('image_transport', 'raw', 'Transport of the colour image: raw (Image on the '
                  'colour topic) or compressed (CompressedImage, JPEG or PNG, on '
                  '<colour topic>/compressed).', choices=COLOR_TRANSPORTS, read_only=True),
        ParamSpec('depth_image_transport', 'raw', 'Transport of the depth image: raw (Image '
                  'on the depth topic) or compressedDepth (CompressedImage, PNG with its '
                  'config header, on <depth topic>/compressedDepth).',
                  choices=DEPTH_TRANSPORTS, read_only=True),
        ParamSpec('sync.tolerance_s', 0.0, 'Colour and depth pair when their stamps differ '
                  'by at most this; 0: exact stamps.', 0.0, 1.0),
        ParamSpec('diagnostics_period_s', 1.0, 'Period of the /diagnostics status (counts, '
                  'latency, memory); 0: none.', 0.0, 3600.0, read_only=True),
        *from_dataclass('pipeline', PipelineConfig),
        *from_dataclass('merge', MergeConfig, read_only=True, fields=MERGE_FIELDS),
        ParamSpec('pair_join.enabled', 'auto', 'The learned merge decision of the learned '
                  'methods: auto, with the network (mo-ransac, mo-ransac-depth); always; never '
                  '(about 150 ms less a lab frame on two cores).', choices=tuple(SWITCH),
                  read_only=True),
        *from_dataclass('pair_join', PairJoinConfig, read_only=True, fields=PAIR_JOIN_FIELDS),
    ]


class SegmenterNode(Node):
    """Plane clusters of every paired colour/depth frame; see the module docstring."""

    def __init__(self, topics: RgbdTopics | None = None) -> None:
        super().__init__('segmenter')
        topics = topics or RgbdTopics().relative()
        self._values = declare_parameters(self, segmenter_specs())
        for name, choices in (('image_transport', COLOR_TRANSPORTS),
                              ('depth_image_transport', DEPTH_TRANSPORTS)):
            if self._values[name] not in choices:
                raise ConfigError(f'{name} must be one of {", ".join(choices)}, got '
                                  f'{self._values[name]!r}')
        self._pipeline = dataclass_from_params('pipeline', PipelineConfig, self._values)
        self._segmenter = self._make_segmenter()
        self._warm_up()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        qos = input_qos(self._values['reliability'])
        overrides = QoSOverridingOptions.with_default_policies()
        self._pairer: StampPairer[Image | CompressedImage, Image | CompressedImage] = (
            StampPairer(self._tolerance_ns()))
        self._slot: LatestSlot[tuple[Image | CompressedImage, Image | CompressedImage,
                                     CameraInfo | None, float]] = LatestSlot()
        self._stats = PipelineStats()
        self._info: CameraInfo | None = None
        self._info_checked = False
        self._marker_frame: str | None = None  # of the last markers, cleared at close
        self._info_seen = threading.Event()
        self._counts = {'paired': 0, 'segmented': 0, 'malformed': 0, 'failed': 0}
        self._busy_s = 0.0
        color_transport = self._values['image_transport']
        depth_transport = self._values['depth_image_transport']
        color_topic = transport_topic(topics.color, color_transport)
        depth_topic = transport_topic(topics.depth, depth_transport)
        self.create_subscription(Image if color_transport == 'raw' else CompressedImage,
                                 color_topic, self._on_color, qos,
                                 qos_overriding_options=overrides)
        self.create_subscription(Image if depth_transport == 'raw' else CompressedImage,
                                 depth_topic, self._on_depth, qos,
                                 qos_overriding_options=overrides)
        self.create_subscription(CameraInfo, topics.camera_info, self._on_info, qos,
                                 qos_overriding_options=overrides)
        self._labels = self.create_publisher(Image, LABELS_TOPIC, output_qos())
        self._clusters = self.create_publisher(PointCloud2, CLUSTERS_TOPIC, output_qos())
        self._planes = self.create_publisher(MarkerArray, PLANES_TOPIC, output_qos())
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                                  output_qos(depth=10))
        if self._values['diagnostics_period_s'] > 0:
            self.create_timer(self._values['diagnostics_period_s'], self._publish_diagnostics)
        self._stop = threading.Event()
        self._worker = threading.Thread(target=self._work, name='segmenter-worker',
                                        daemon=True)
        self._worker.start()
        precision = getattr(self._segmenter, 'precision', None)
        network = '' if precision is None else (
            f', network {precision.precision}: {precision.reason}')
        self.get_logger().info(
            f'segmenting {self.resolve_topic_name(color_topic)} + '
            f'{self.resolve_topic_name(depth_topic)} with {self._values["method"]} '
            f'({self._pipeline.num_points} points, {self._values["reliability"]}{network})')

    def _make_segmenter(self) -> PlaneSegmenter:
        """
        Build the segmenter the parameters name.

        The segmenter the parameters name (the learned methods with the node's merge
        thresholds, weights, device, runtime and precision); MethodUnavailableError /
        ConfigError when it cannot be built (unknown method, missing weights, bad merge
        thresholds).
        """
        from moransac_core.inference.methods import make_segmenter

        values = self._values
        return make_segmenter(values['method'], seed=values['pipeline.seed'],
                              weights=values['model_path'] or None,
                              precision=values['precision'], runtime=values['runtime'],
                              merge=dataclass_from_params('merge', MergeConfig, values),
                              pair_join=PairJoinConfig(
                                  enabled=SWITCH[values['pair_join.enabled']],
                                  **{name: values[f'pair_join.{name}']
                                     for name in PAIR_JOIN_FIELDS}),
                              device=values['device'])

    def _warm_up(self) -> None:
        # The first segmentation pays one-off costs (Open3D's thread pools, torch kernels):
        # pay them on a small flat frame now rather than on the first camera frame.
        start = time.perf_counter()
        K = np.array([[100.0, 0.0, 32.0], [0.0, 100.0, 24.0], [0.0, 0.0, 1.0]])
        flat = Frame(rgb=np.full((48, 64, 3), 128, np.uint8),
                     depth_m=np.full((48, 64), 0.8, np.float32), K=K, name='warm-up')
        segment_frame(flat, self._segmenter, self._pipeline)
        self.get_logger().info(f'warmed up in {time.perf_counter() - start:.1f} s')

    # --- callbacks: never block -----------------------------------------------------------

    def _on_color(self, msg: Image | CompressedImage) -> None:
        self._offer(self._pairer.add_first(stamp_to_ns(msg.header.stamp), msg))

    def _on_depth(self, msg: Image | CompressedImage) -> None:
        self._offer(self._pairer.add_second(stamp_to_ns(msg.header.stamp), msg))

    def _on_info(self, msg: CameraInfo) -> None:
        if not self._info_checked:  # once: camera_info does not change while a camera runs
            self._info_checked = True
            for warning in camera_info_warnings(msg):
                self.get_logger().warning(warning)
        self._info = msg
        self._info_seen.set()

    def _offer(self, pair: tuple[Image | CompressedImage, Image | CompressedImage] | None,
               ) -> None:
        if pair is not None:
            self._counts['paired'] += 1
            self._slot.put((*pair, self._info, time.monotonic()))

    def _tolerance_ns(self) -> int:
        return round(self._values['sync.tolerance_s'] * 1e9)

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        values = dict(self._values, **{p.name: p.value for p in parameters})
        try:
            pipeline = dataclass_from_params('pipeline', PipelineConfig, values)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._values, self._pipeline = values, pipeline
        self._pairer.tolerance_ns = self._tolerance_ns()
        if hasattr(self._segmenter, 'seed'):  # the next frame's draws follow pipeline.seed
            self._segmenter.seed = pipeline.seed
        return SetParametersResult(successful=True)

    # --- worker ---------------------------------------------------------------------------

    def _work(self) -> None:
        while not self._stop.is_set():
            item = self._slot.take(timeout_s=0.2)
            if item is not None:
                self._process(*item)

    def _process(self, color: Image | CompressedImage, depth: Image | CompressedImage,
                 info: CameraInfo | None, arrived_s: float) -> None:
        stamp = color.header.stamp
        if info is None:
            # The first camera_info can be taken by the executor just after the images it
            # came with; wait for it here, in the worker, rather than skip that frame.
            self._info_seen.wait(INFO_WAIT_S)
            info = self._info
        try:
            if isinstance(color, CompressedImage):
                color = decode_compressed(color)
            if isinstance(depth, CompressedImage):
                depth = decode_compressed_depth(depth)
            frame = rgbd_frame(color, depth, info, f'frame {stamp.sec}.{stamp.nanosec:09d}')
        except (ConversionError, FrameError) as exc:
            self._counts['malformed'] += 1
            self._stats.rejected(str(exc))
            self.get_logger().warning(f'skipping frame {stamp.sec}.{stamp.nanosec:09d}: {exc}',
                                      throttle_duration_sec=LOG_PERIOD_S)
            return
        start = time.perf_counter()
        try:
            result = segment_frame(frame, self._segmenter, self._pipeline)
            valid, xyz, labels = result.labelled_points(frame)  # back-projected once
            header = color.header
            self._labels.publish(label_image(result.labels, header))
            self._clusters.publish(labelled_cloud(xyz, frame.rgb.reshape(-1, 3)[valid],
                                                  labels, header))
            self._planes.publish(plane_markers(summarize_clusters(xyz, labels), header))
            self._marker_frame = header.frame_id
        except Exception as exc:  # the worker must outlive any one frame
            self._counts['failed'] += 1
            self._stats.rejected(f'{type(exc).__name__}: {exc}')
            self.get_logger().error(
                f'frame {stamp.sec}.{stamp.nanosec:09d} failed: {type(exc).__name__}: {exc}\n'
                f'{traceback.format_exc()}', throttle_duration_sec=LOG_PERIOD_S)
            return
        seconds = time.perf_counter() - start
        self._stats.latency(time.monotonic() - arrived_s)
        self._stats.accepted()
        self._counts['segmented'] += 1
        self._busy_s += seconds
        self.get_logger().info(f'{result.planes.shape[0]} planes in {seconds * 1e3:.0f} ms',
                               throttle_duration_sec=LOG_PERIOD_S)

    def diagnostics(self) -> DiagnosticArray:
        """Return the ``/diagnostics`` status now (its window restarts)."""
        c = self._counts
        snapshot = self._stats.snapshot(c['paired'], c['segmented'], self._slot.dropped,
                                        c['malformed'], self._pairer.unpaired,
                                        self._pairer.pending, c['failed'])
        return diagnostic_array(snapshot, Header(stamp=self.get_clock().now().to_msg()))

    def _publish_diagnostics(self) -> None:
        self._diagnostics.publish(self.diagnostics())

    def summary(self) -> str:
        """One line of frame counts."""
        c = self._counts
        mean_ms = self._busy_s / c['segmented'] * 1e3 if c['segmented'] else 0.0
        return (f'{c["paired"]} frames paired, {c["segmented"]} segmented, '
                f'{self._slot.dropped} stale dropped, {c["malformed"]} malformed skipped, '
                f'{c["failed"]} failed, '
                f'{self._pairer.unpaired} images unpaired; {mean_ms:.0f} ms per frame')

    def close(self) -> None:
        """Stop the worker after the frame it is on; clear the markers it published."""
        self._stop.set()
        self._slot.close()
        self._worker.join(timeout=30.0)
        if self._marker_frame is not None:  # RViz would show the last planes forever
            header = Header(frame_id=self._marker_frame)
            self._planes.publish(MarkerArray(markers=[Marker(header=header,
                                                             action=Marker.DELETEALL)]))
            self._planes.wait_for_all_acked(Duration(seconds=CLEAR_ACK_S))
        self.get_logger().info(self.summary())


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run moransac_ros segmenter``."""
    return run_node('segmenter', SegmenterNode, argv=argv)


if __name__ == '__main__':
    sys.exit(main())
