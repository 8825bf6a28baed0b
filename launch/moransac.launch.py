"""
Launch the segmenter and grasp_planner, optionally replay a bag into them and open RViz.

    ros2 launch moransac_ros moransac.launch.py
    ros2 launch moransac_ros moransac.launch.py bag:=/path/to/bag params_file:=my.yaml rviz:=true
    ros2 launch moransac_ros moransac.launch.py namespace:=robot1 camera_namespace:=robot1 \\
        camera_name:=d435

Arguments:

- ``namespace``: the nodes' namespace (their topics are relative: ``robot1`` puts the
  clusters on ``/robot1/moransac/clusters``).
- ``camera_namespace``, ``camera_name``: the RealSense driver's topic prefix
  (``<camera_namespace>/<camera_name>/color/image_raw``, ``.../aligned_depth_to_color/
  image_raw``, ``.../color/camera_info``; ``camera`` and ``camera`` by default, as the driver
  names them), remapped onto the segmenter's inputs. Relative, so inside ``namespace``; a
  leading ``/`` makes them absolute.
- ``bag``: a rosbag2 folder to replay instead of a live camera. The replay starts when the
  segmenter reports ready (its ``segmenting <colour> + <depth> with <method>`` line, logged
  after the warm-up segmentation and once its subscriptions exist), waits ``replay_delay``
  seconds for discovery, and publishes ``/clock`` from the recorded stamps.
- ``use_sim_time``: the nodes run on ``/clock``; ``auto`` (the default) means true when a bag
  is given, false for a live camera.
- ``params_file``: one more YAML for every node, after the shipped ones (keyed ``/**:`` or by
  node name, e.g. ``segmenter: {ros__parameters: {method: o3d-patches}}``).
- ``rviz``: open RViz with the cloud (camera colours), the plane patches (one colour a
  cluster, as in the overlays; unassigned points have none), the grasp pose and the colour
  image, on this launch's topics (its namespace and camera prefix).
- ``fixed_frame``: RViz's fixed frame; the camera's optical frame by default, which needs no
  TF. The grid lies in the frame's horizontal plane: XZ in an ``*_optical_frame`` (y down),
  XY otherwise (``base`` on a live cell, where the grasp planner broadcasts TF, or
  ``camera_link`` with the RealSense driver's or a recorded ``/tf_static``).

Each node reads its own ``config/<node>.yaml`` (the grasp planner also ``config/robot.yaml``,
the robot cell), then ``params_file`` when given.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import yaml
from ament_index_python.packages import get_package_share_directory
from launch import LaunchContext, LaunchDescription
from launch.action import Action
from launch.actions import DeclareLaunchArgument, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessIO
from launch.events.process import ProcessIO
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = 'moransac_ros'
CONFIG_FILES = {'grasp_planner': ['grasp_planner.yaml', 'robot.yaml']}
CAMERA_FRAME = 'camera_color_optical_frame'
"""The RealSense colour optical frame (RgbdTopics' frame_id), RViz's default fixed frame."""
SEGMENTER_INPUT_PREFIX = 'camera/camera'
"""The prefix of the segmenter's relative input names (RealSense's defaults, RgbdTopics)."""
CAMERA_STREAMS = ('color/image_raw', 'color/image_raw/compressed', 'color/camera_info',
                  'aligned_depth_to_color/image_raw',
                  'aligned_depth_to_color/image_raw/compressedDepth')
READY_TEXT = 'segmenting '
"""The start of the segmenter's ready line: logged after the warm-up and its subscriptions."""
TRUE = ('true', '1', 'yes', 'on')
OPTICAL_SUFFIX = '_optical_frame'
"""REP 103's suffix of camera frames with z forward, x right and y down."""


def camera_prefix(camera_namespace: str, camera_name: str) -> str:
    """``<camera_namespace>/<camera_name>``; absolute when the namespace starts with ``/``."""
    parts = [p.strip('/') for p in (camera_namespace, camera_name) if p.strip('/')]
    return ('/' if camera_namespace.startswith('/') else '') + '/'.join(parts)


def camera_remappings(camera_namespace: str, camera_name: str) -> list[tuple[str, str]]:
    """The segmenter's relative inputs onto the camera's topics (none when they agree)."""
    prefix = camera_prefix(camera_namespace, camera_name)
    if prefix == SEGMENTER_INPUT_PREFIX:
        return []
    return [(f'{SEGMENTER_INPUT_PREFIX}/{s}', f'{prefix}/{s}') for s in CAMERA_STREAMS]


def resolve(name: str, namespace: str) -> str:
    """A topic name as a node in ``namespace`` resolves it (absolute names stay)."""
    if name.startswith('/'):
        return name
    return '/' + '/'.join(p for p in (namespace.strip('/'), name) if p)


def rviz_config(template: dict, namespace: str, camera: str, fixed_frame: str) -> dict:
    """
    The shipped RViz config (``template``, its topics un-namespaced) for one launch: each topic
    in ``namespace``, the colour image under the ``camera`` prefix, the fixed frame and the
    grid in that frame's horizontal plane.
    """
    config = yaml.safe_load(yaml.safe_dump(template))  # a deep copy
    manager = config['Visualization Manager']
    color = f'/{SEGMENTER_INPUT_PREFIX}/color/image_raw'
    for display in manager['Displays']:
        if 'Topic' in display:
            topic = display['Topic']['Value']
            display['Topic']['Value'] = (
                resolve(f'{camera}/color/image_raw', namespace) if topic == color
                else resolve(topic.lstrip('/'), namespace))
        if display['Class'].endswith('/Grid'):
            display['Plane'] = 'XZ' if fixed_frame.endswith(OPTICAL_SUFFIX) else 'XY'
    manager['Global Options']['Fixed Frame'] = fixed_frame
    return config


def _rviz(share: str, namespace: str, camera: str, fixed_frame: str) -> Node:
    template = yaml.safe_load(Path(share, 'launch', 'moransac.rviz').read_text())
    config = rviz_config(template, namespace, camera, fixed_frame)
    handle, path = tempfile.mkstemp(prefix='moransac-', suffix='.rviz')
    with os.fdopen(handle, 'w') as out:
        yaml.safe_dump(config, out, sort_keys=False)
    return Node(package='rviz2', executable='rviz2', name='rviz2', output='screen',
                arguments=['-d', path])


def _nodes(context: LaunchContext) -> list[Action]:
    share = get_package_share_directory(PACKAGE)

    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    params_file, bag, namespace = arg('params_file'), arg('bag'), arg('namespace')
    sim_time = arg('use_sim_time').lower()
    use_sim_time = bool(bag) if sim_time == 'auto' else sim_time in TRUE

    def parameters(node: str, extra: dict) -> list:
        files = [os.path.join(share, 'config', name) for name in CONFIG_FILES.get(
            node, [f'{node}.yaml'])]
        return files + ([params_file] if params_file else []) + [extra]

    clock = {'use_sim_time': use_sim_time}  # the replay publishes /clock: not on it itself

    segmenter = Node(package=PACKAGE, executable='segmenter', name='segmenter',
                     namespace=namespace, parameters=parameters('segmenter', clock),
                     remappings=camera_remappings(arg('camera_namespace'), arg('camera_name')),
                     output='screen')
    actions: list[Action] = [
        segmenter,
        Node(package=PACKAGE, executable='grasp_planner', name='grasp_planner',
             namespace=namespace, parameters=parameters('grasp_planner', clock), output='screen'),
    ]
    if bag:
        replay = Node(package=PACKAGE, executable='replay', name='replay', namespace=namespace,
                      parameters=parameters('replay', {
                          'bag': bag, 'clock': True,
                          'delay': float(arg('replay_delay'))}),
                      output='screen')
        ready = _when_ready(replay)  # one handler for both streams: the replay starts once
        actions.append(RegisterEventHandler(OnProcessIO(
            target_action=segmenter, on_stdout=ready, on_stderr=ready)))
    if arg('rviz').lower() in TRUE:
        actions.append(_rviz(share, namespace, camera_prefix(
            arg('camera_namespace'), arg('camera_name')), arg('fixed_frame')))
    return actions


def _when_ready(replay: Node):
    """A ProcessIO handler that starts ``replay`` once, at the segmenter's ready line."""
    seen = {'text': '', 'started': False}

    def handle(event: ProcessIO) -> list[Action] | None:
        if seen['started']:
            return None
        seen['text'] = (seen['text'] + event.text.decode(errors='replace'))[-4096:]
        if not any(READY_TEXT in line and ' with ' in line
                   for line in seen['text'].splitlines()):
            return None
        seen['started'] = True
        return [replay]

    return handle


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='',
                              description="The nodes' namespace (their topics are relative)"),
        DeclareLaunchArgument('camera_namespace', default_value='camera',
                              description="The RealSense driver's camera_namespace"),
        DeclareLaunchArgument('camera_name', default_value='camera',
                              description="The RealSense driver's camera_name"),
        DeclareLaunchArgument('params_file', default_value='',
                              description="YAML with the nodes' parameters (/** or node name "
                              'keys), after the shipped ones'),
        DeclareLaunchArgument('bag', default_value='',
                              description='rosbag2 folder to replay; empty for a live camera'),
        DeclareLaunchArgument('use_sim_time', default_value='auto',
                              description='Run the nodes on /clock: true, false, or auto (true '
                              'when a bag is given)'),
        DeclareLaunchArgument('replay_delay', default_value='3.5',
                              description='Seconds the replay waits after the segmenter is '
                              'ready, for DDS discovery'),
        DeclareLaunchArgument('rviz', default_value='false',
                              description='Open RViz with clusters, planes and grasp pose'),
        DeclareLaunchArgument('fixed_frame', default_value=CAMERA_FRAME,
                              description="RViz's fixed frame (the grid lies in its "
                              'horizontal plane)'),
        OpaqueFunction(function=_nodes),
    ])
