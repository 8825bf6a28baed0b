"""
The launch file: its nodes, arguments and RViz config agree with the nodes, and it runs for real
through the Jazzy ``launch`` and ``launch_ros`` (vendored in ``../shared``) over DDS: a bag
written here replays once the segmenter is ready, on sim time, 3 clouds of 3 frames, and a
namespaced launch puts the clouds under its namespace.
"""

from __future__ import annotations

import ast
import importlib.util
import itertools
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from helpers import analytic_frame

from moransac_core.io.bag import RgbdTopics, write_rgbd_bag
from moransac_ros.grasp_planner import MARKER_TOPIC, POSE_TOPIC
from moransac_ros.segmenter import CLUSTERS_TOPIC, PLANES_TOPIC

ROOT = Path(__file__).resolve().parents[1]
NODES = {'segmenter', 'grasp_planner', 'replay'}
VENDOR = ROOT.parent / 'shared' / 'vendor' / 'ros2-launch-jazzy'
ARGUMENTS = {'namespace', 'camera_namespace', 'camera_name', 'params_file', 'bag',
             'use_sim_time', 'replay_delay', 'rviz', 'fixed_frame'}
START_NS = 1_700_000_000_000_000_000
_DOMAINS = itertools.count()


def _calls(tree: ast.AST, name: str) -> list[ast.Call]:
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call)
            and getattr(n.func, 'id', getattr(n.func, 'attr', None)) == name]


def _constants(tree: ast.Module) -> dict[str, object]:
    return {t.id: n.value.value for n in tree.body if isinstance(n, ast.Assign)
            and isinstance(n.value, ast.Constant) for t in n.targets if isinstance(t, ast.Name)}


def _keywords(call: ast.Call, constants: dict[str, object] | None = None) -> dict[str, object]:
    out: dict[str, object] = {}
    for keyword in call.keywords:
        if isinstance(keyword.value, ast.Constant):
            out[keyword.arg] = keyword.value.value
        elif isinstance(keyword.value, ast.Name) and keyword.value.id in (constants or {}):
            out[keyword.arg] = constants[keyword.value.id]
    return out


def test_launch_starts_every_node_with_its_config() -> None:
    tree = ast.parse((ROOT / 'launch' / 'moransac.launch.py').read_text())
    nodes = [_keywords(call, _constants(tree)) for call in _calls(tree, 'Node')]
    ours = {n['executable'] for n in nodes if n.get('package') == 'moransac_ros'}
    assert ours == NODES
    assert all(n['name'] == n['executable'] for n in nodes if n.get('package') == 'moransac_ros')
    arguments = {_keywords(c).get('name') or c.args[0].value
                 for c in _calls(tree, 'DeclareLaunchArgument')}
    assert arguments == ARGUMENTS
    for node in NODES:
        assert (ROOT / 'config' / f'{node}.yaml').is_file()


def _rviz_template() -> dict:
    return yaml.safe_load((ROOT / 'launch' / 'moransac.rviz').read_text())


def _topics(config: dict) -> dict[str, set[str]]:
    topics: dict[str, set[str]] = {}
    for display in config['Visualization Manager']['Displays']:
        if 'Topic' in display:
            topics.setdefault(display['Class'].split('/')[-1], set()).add(
                display['Topic']['Value'])
    return topics


def test_rviz_shows_clusters_planes_and_grasp() -> None:
    config = _rviz_template()
    displays = config['Visualization Manager']['Displays']
    # The nodes' names are relative; RViz shows them as an un-namespaced launch resolves them.
    assert _topics(config) == {
        'PointCloud2': {'/' + CLUSTERS_TOPIC.lstrip('/')},
        'MarkerArray': {'/' + PLANES_TOPIC.lstrip('/')},
        'Pose': {'/' + POSE_TOPIC.lstrip('/')}, 'Marker': {'/' + MARKER_TOPIC.lstrip('/')},
        'Image': {RgbdTopics().color}}
    clouds = {d['Name']: d for d in displays if d['Class'].endswith('PointCloud2')}
    # Shown by default: the camera's colours, so that unassigned points (label 0) are not
    # coloured like a cluster; the label channel is one click away.
    shown = [d for d in clouds.values() if d['Enabled']]
    assert [d['Color Transformer'] for d in shown] == ['RGB8']
    assert any(d.get('Channel Name') == 'label' and not d['Enabled'] for d in clouds.values())
    options = config['Visualization Manager']['Global Options']
    assert options['Fixed Frame'] == RgbdTopics().frame_id
    # The camera's optical frame has y down: its horizontal plane is XZ.
    assert next(d for d in displays if d['Class'].endswith('/Grid'))['Plane'] == 'XZ'


def _launch_module(tmp_path: Path):
    """The launch file as a module, imported with the vendored launch."""
    if _launch_missing() is not None:
        pytest.skip(_launch_missing())
    paths = [str(VENDOR), str(_stand_in(tmp_path / 'stand_in'))]
    sys.path[:0] = paths
    try:
        spec = importlib.util.spec_from_file_location(
            'moransac_launch', ROOT / 'launch' / 'moransac.launch.py')
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    except ImportError as error:  # launch_ros needs modules without wheels here
        pytest.skip(f'launch file not importable: {error}')
    finally:
        for path in paths:
            sys.path.remove(path)
    return module


def test_rviz_follows_the_launch_namespace_camera_and_frame(tmp_path: Path) -> None:
    launch = _launch_module(tmp_path)
    template = _rviz_template()
    config = launch.rviz_config(template, 'robot1', 'cam/d435', 'base')
    assert _topics(config) == {
        'PointCloud2': {'/robot1/moransac/clusters'}, 'MarkerArray': {'/robot1/moransac/planes'},
        'Pose': {'/robot1/moransac/grasp_pose'}, 'Marker': {'/robot1/moransac/grasp_marker'},
        'Image': {'/robot1/cam/d435/color/image_raw'}}
    assert config['Visualization Manager']['Global Options']['Fixed Frame'] == 'base'
    grid = next(d for d in config['Visualization Manager']['Displays']
                if d['Class'].endswith('/Grid'))
    assert grid['Plane'] == 'XY'  # base is z up
    # An absolute camera prefix stays absolute; no namespace leaves the template's names.
    absolute = launch.rviz_config(template, 'robot1', '/cam/d435', RgbdTopics().frame_id)
    assert _topics(absolute)['Image'] == {'/cam/d435/color/image_raw'}
    assert _topics(launch.rviz_config(template, '', 'camera/camera', RgbdTopics().frame_id)) \
        == _topics(template)
    assert template == _rviz_template()  # not changed in place


# -- the launch file run for real ------------------------------------------------------------

def _domain_id() -> int:
    """A ROS domain of its own for each test (0-101 are safe with Fast DDS on Linux)."""
    return 10 + (os.getpid() * 19 + 11 + next(_DOMAINS)) % 90


def _launch_missing() -> str | None:
    if not (VENDOR / 'launch' / '__init__.py').is_file():
        return f'no vendored launch at {VENDOR}'
    for module in ('osrf_pycommon', 'lark', 'yaml', 'ament_index_python', 'lifecycle_msgs'):
        if importlib.util.find_spec(module) is None:
            return f'{module} is not installed (launch needs it)'
    return None


needs_launch = pytest.mark.skipif(_launch_missing() is not None,
                                  reason=_launch_missing() or '')

_DRIVER = """
import sys
from launch import LaunchService
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
service = LaunchService(argv=sys.argv[2:])
arguments = [tuple(a.split(':=', 1)) for a in sys.argv[2:]]
service.include_launch_description(IncludeLaunchDescription(
    PythonLaunchDescriptionSource(sys.argv[1]), launch_arguments=arguments))
sys.exit(service.run())
"""


def _prefix(tmp_path: Path) -> Path:
    """
    An ament prefix with moransac_ros as ``ros2 launch`` finds it: the package marker, the
    share folder (this checkout's config and launch) and executables that run this Python.
    """
    prefix = tmp_path / 'prefix'
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'moransac_ros'
    marker.parent.mkdir(parents=True)
    marker.touch()
    share = prefix / 'share' / 'moransac_ros'
    share.mkdir()
    for name in ('config', 'launch'):
        (share / name).symlink_to(ROOT / name)
    lib = prefix / 'lib' / 'moransac_ros'
    lib.mkdir(parents=True)
    for node in NODES:
        launcher = lib / node
        launcher.write_text(f'#!/bin/sh\nexec {sys.executable} -m moransac_ros.{node} "$@"\n')
        launcher.chmod(0o755)
    _stand_in(tmp_path / 'stand_in')
    return prefix


def _stand_in(folder: Path) -> Path:
    """
    launch_ros imports composition_interfaces.srv at import time; no wheel exists for it and
    only composable nodes use it: a stand-in module in ``folder``.
    """
    stand_in = folder / 'composition_interfaces'
    stand_in.mkdir(parents=True)
    (stand_in / '__init__.py').write_text('from . import srv  # noqa: F401\n')
    (stand_in / 'srv.py').write_text('class LoadNode:\n    Request = None\n')
    return folder


class Launch:
    """``moransac.launch.py`` under a LaunchService in a process of its own (its own group)."""

    def __init__(self, tmp_path: Path, domain: int, arguments: dict[str, str]) -> None:
        prefix = _prefix(tmp_path)
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1',
                   AMENT_PREFIX_PATH=os.pathsep.join([str(prefix), sys.prefix]),
                   PYTHONPATH=os.pathsep.join([str(VENDOR), str(tmp_path / 'stand_in'),
                                               str(ROOT), os.environ.get('PYTHONPATH', '')]))
        self.log_path = tmp_path / 'launch.log'
        self._log = self.log_path.open('w')
        self.process = subprocess.Popen(
            [sys.executable, '-c', _DRIVER, str(ROOT / 'launch' / 'moransac.launch.py'),
             *(f'{k}:={v}' for k, v in arguments.items())],
            env=env, stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True)

    @property
    def log(self) -> str:
        return self.log_path.read_text()

    def stop(self) -> int:
        """SIGINT, as Ctrl-C: launch shuts its nodes down; the group is killed if it hangs."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait()
        self._log.close()
        return self.process.returncode

    def __enter__(self) -> Launch:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _params_file(tmp_path: Path) -> Path:
    """A fast method for every segmenter, however named or namespaced (``/**``)."""
    path = tmp_path / 'fast.yaml'
    path.write_text("'/**':\n  ros__parameters:\n    method: ransac\n"
                    '    pipeline: {num_points: 4000}\n')
    return path


def _mo_ransac_file(tmp_path: Path) -> Path:
    """The shipped method and weights, as the segmenter's own YAML sets them (``/**``)."""
    path = tmp_path / 'mo_ransac.yaml'
    path.write_text("'/**':\n  ros__parameters:\n    method: mo-ransac\n")
    return path


def _bag(tmp_path: Path, topics: RgbdTopics | None = None) -> list[int]:
    write_rgbd_bag(tmp_path / 'bag', [analytic_frame()] * 3, topics=topics or RgbdTopics(),
                   start_ns=START_NS)
    return [START_NS + i * 1_000_000_000 for i in range(3)]


def _parameter(probe, node: str, name: str):
    from rcl_interfaces.srv import GetParameters

    client = probe.node.create_client(GetParameters, f'{node}/get_parameters')
    assert probe.spin_until(client.service_is_ready, 30), node
    future = client.call_async(GetParameters.Request(names=[name]))
    assert probe.spin_until(future.done, 10), node
    return future.result().values[0].bool_value


@needs_launch
def test_launch_replays_a_bag_into_mo_ransac_once_it_is_ready(tmp_path: Path) -> None:
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import PointCloud2
    from std_srvs.srv import Trigger

    from moransac_ros.conversions import stamp_to_ns
    from moransac_ros.tools.harness import Probe

    stamps = _bag(tmp_path)
    domain = _domain_id()
    topics = {'/moransac/clusters': PointCloud2, '/clock': Clock}
    with Probe(topics, domain) as probe, Launch(tmp_path, domain, {
            'bag': str(tmp_path / 'bag'), 'params_file': str(_mo_ransac_file(tmp_path))}) as run:
        clouds = probe.received['/moransac/clusters']
        probe.spin_until(lambda: len(clouds) >= 3 or run.process.poll() is not None, 120)
        assert [stamp_to_ns(c.msg.header.stamp) for c in clouds] == stamps, run.log
        # /clock from the replay: the recorded stamps (one before each message), and sim time
        # running on between them, within the bag's span.
        clocks = {stamp_to_ns(c.msg.clock) for c in probe.received['/clock']}
        assert set(stamps) <= clocks and min(clocks) == min(stamps), sorted(clocks)
        assert max(clocks) == max(stamps), sorted(clocks)
        # Both nodes run on the replayed /clock (use_sim_time defaults to true with a bag).
        assert _parameter(probe, '/segmenter', 'use_sim_time') is True
        assert _parameter(probe, '/grasp_planner', 'use_sim_time') is True
        # The grasp planner saw the clouds: ~/pick answers from them.
        client = probe.node.create_client(Trigger, '/grasp_planner/pick')
        assert probe.spin_until(client.service_is_ready, 30)
        future = client.call_async(Trigger.Request())
        assert probe.spin_until(future.done, 60), run.log
        answer = future.result().message
        assert answer.startswith('dry run: pick of cluster'), (answer, run.log)
    log = run.log
    # The replay started only after the segmenter's ready line.
    ready = log.index('segmenting ')
    assert ready < log.index('[replay'), log
    assert ' with mo-ransac (' in log[ready:].split('\n', 1)[0], log
    assert 'replayed' in log, log


@needs_launch
def test_namespaced_launch_with_a_camera_prefix(tmp_path: Path) -> None:
    from sensor_msgs.msg import PointCloud2

    from moransac_ros.conversions import stamp_to_ns
    from moransac_ros.tools.harness import Probe

    camera = RgbdTopics('/cam/d435/color/image_raw',
                        '/cam/d435/aligned_depth_to_color/image_raw',
                        '/cam/d435/color/camera_info')
    stamps = _bag(tmp_path, camera)
    domain = _domain_id()
    topics = {'/robot1/moransac/clusters': PointCloud2, '/moransac/clusters': PointCloud2}
    with Probe(topics, domain) as probe, Launch(tmp_path, domain, {
            'bag': str(tmp_path / 'bag'), 'params_file': str(_params_file(tmp_path)),
            'namespace': 'robot1', 'camera_namespace': 'cam', 'camera_name': 'd435'}) as run:
        clouds = probe.received['/robot1/moransac/clusters']
        probe.spin_until(lambda: len(clouds) >= 3 or run.process.poll() is not None, 120)
        assert [stamp_to_ns(c.msg.header.stamp) for c in clouds] == stamps, run.log
        assert probe.received['/moransac/clusters'] == []
