"""The launch file and RViz config agree with the nodes (launch itself is not installed here)."""

from __future__ import annotations

import ast
from pathlib import Path

import yaml

from moransac_core.bag import RgbdTopics
from moransac_ros.grasp_planner import MARKER_TOPIC, POSE_TOPIC
from moransac_ros.segmenter import CLUSTERS_TOPIC, PLANES_TOPIC

ROOT = Path(__file__).resolve().parents[1]
NODES = {'segmenter', 'grasp_planner', 'replay'}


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
    assert arguments == {'params_file', 'bag', 'rviz'}
    for node in NODES:
        assert (ROOT / 'config' / f'{node}.yaml').is_file()


def test_rviz_shows_clusters_planes_and_grasp() -> None:
    config = yaml.safe_load((ROOT / 'launch' / 'moransac.rviz').read_text())
    displays = config['Visualization Manager']['Displays']
    topics = {d['Class'].split('/')[-1]: d['Topic']['Value'] for d in displays if 'Topic' in d}
    assert topics['PointCloud2'] == CLUSTERS_TOPIC
    assert topics['MarkerArray'] == PLANES_TOPIC
    assert topics['Pose'] == POSE_TOPIC and topics['Marker'] == MARKER_TOPIC
    assert topics['Image'] == RgbdTopics().color
    clusters = next(d for d in displays if d['Class'].endswith('PointCloud2'))
    assert clusters['Channel Name'] == 'label'
    frame = config['Visualization Manager']['Global Options']['Fixed Frame']
    assert frame == RgbdTopics().frame_id
