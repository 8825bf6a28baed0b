"""The YAML files in config/ mirror the defaults the nodes declare from the core dataclasses."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

import pytest
import yaml

from moransac_core.grasp import GraspConfig
from moransac_core.inference.frame import PipelineConfig
from moransac_core.inference.merge import MergeConfig
from moransac_core.inference.methods import METHODS

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def _flatten(tree: dict[str, Any], prefix: str = '') -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        flat.update(_flatten(value, f'{name}.') if isinstance(value, dict) else {name: value})
    return flat


# Files that hold more parameters of a node (the grasp planner's robot cell).
EXTRA_FILES = {'grasp_planner': ['robot.yaml']}
# The top-level key a node's files may have (the others: /** or, for now, the node name).
KEYS = {'grasp_planner': ('/**',)}


def _node_params(node: str) -> dict[str, Any]:
    params: dict[str, Any] = {}
    for name in [f'{node}.yaml', *EXTRA_FILES.get(node, [])]:
        config = yaml.safe_load((CONFIG / name).read_text())
        # /** (every node), not the node name: a namespaced or renamed node still reads it.
        keys = KEYS.get(node, ('/**', node))
        assert len(config) == 1 and next(iter(config)) in keys, f'{name} is keyed {keys}'
        flat = _flatten(next(iter(config.values()))['ros__parameters'])
        assert not set(flat) & set(params), f'{name} repeats parameters'
        params.update({k: tuple(v) if isinstance(v, list) and v else v
                       for k, v in flat.items()})
    return params


def _specs(node: str):
    from moransac_ros.grasp_planner import grasp_planner_specs
    from moransac_ros.replay import replay_specs
    from moransac_ros.segmenter import segmenter_specs

    return {'segmenter': segmenter_specs, 'grasp_planner': grasp_planner_specs,
            'replay': replay_specs}[node]()


@pytest.mark.parametrize('node', ['segmenter', 'grasp_planner', 'replay'])
def test_node_yaml_mirrors_declared_defaults(node: str) -> None:
    params = _node_params(node)
    declared = {spec.name: spec.default for spec in _specs(node)}
    # Left out on purpose: the bag comes from the command line, an empty list has no type.
    omitted = {'bag', 'topics'} if node == 'replay' else set()
    assert set(params) == set(declared) - omitted
    for name, value in params.items():
        assert value == declared[name] and type(value) is type(declared[name]), name
        if isinstance(value, tuple):  # a double array parameter: YAML ints would not load
            assert all(type(v) is float for v in value), name


def test_segmenter_yaml_mirrors_core_dataclasses() -> None:
    params = _node_params('segmenter')
    pipeline, merge = PipelineConfig(), MergeConfig()
    assert {k: params[f'pipeline.{k}'] for k in ('num_points', 'normals_knn', 'seed')} == {
        'num_points': pipeline.num_points, 'normals_knn': pipeline.normals_knn,
        'seed': pipeline.seed}
    assert params['merge.max_gap_m'] == merge.max_gap_m
    assert params['merge.min_plane_fraction'] == merge.min_plane_fraction
    assert params['method'] in METHODS


def test_grasp_planner_yaml_mirrors_target_config() -> None:
    params = _node_params('grasp_planner')
    assert params['target.min_cluster_points'] == GraspConfig().min_cluster_points


def test_grasp_planner_yaml_mirrors_frames_config() -> None:
    from moransac_core.robot.frames import FramesConfig

    params = _node_params('grasp_planner')
    frames = {k.removeprefix('frames.'): v for k, v in params.items() if k.startswith('frames.')}
    assert frames == asdict(FramesConfig())
