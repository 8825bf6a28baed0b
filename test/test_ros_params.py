"""Parameter specs: derived from the core dataclasses, ranges consistent with their checks."""

from __future__ import annotations

import pytest

from moransac_core.errors import ConfigError
from moransac_core.inference.frame import PipelineConfig
from moransac_core.inference.merge import MergeConfig
from moransac_ros.params import (
    ParamSpec,
    attribute_docs,
    dataclass_from_params,
    descriptor,
    specs_from_dataclass,
)
from moransac_ros.segmenter import segmenter_specs


def test_descriptions_come_from_the_dataclass_docstrings() -> None:
    docs = attribute_docs(MergeConfig)
    assert set(docs) >= {'graph_neighbours', 'max_gap_m', 'plane_distance_m',
                         'min_plane_fraction'}
    assert docs['max_gap_m'].startswith('[β] Merge only clusters')
    specs = {s.name: s for s in specs_from_dataclass('merge', MergeConfig,
                                                     fields=['max_gap_m'])}
    assert list(specs) == ['merge.max_gap_m']
    assert specs['merge.max_gap_m'].default == MergeConfig().max_gap_m
    assert specs['merge.max_gap_m'].description == docs['max_gap_m']


def test_every_segmenter_parameter_is_described_with_a_range() -> None:
    for spec in segmenter_specs():
        assert spec.description and spec.description != spec.name.split('.')[-1], spec.name
        if isinstance(spec.default, (int, float)) and not isinstance(spec.default, bool):
            assert spec.low is not None and spec.high is not None, spec.name
            assert spec.low <= spec.default <= spec.high, spec.name


def test_descriptor_carries_range_choices_and_read_only() -> None:
    specs = {s.name: s for s in segmenter_specs()}
    num_points = descriptor(specs['pipeline.num_points'])
    assert (num_points.integer_range[0].from_value, num_points.integer_range[0].to_value) == (
        64, 1_000_000)
    method = descriptor(specs['method'])
    assert method.read_only and 'o3d-patches' in method.description
    assert descriptor(specs['sync.tolerance_s']).floating_point_range[0].to_value == 1.0
    assert method.additional_constraints.startswith('One of: ') and \
        'o3d-patches' in method.additional_constraints
    # A value the dataclass bounds on one side only shows that side, not a +-1e300 range.
    half = descriptor(ParamSpec('x', 1.0, 'x', 0.0, None))
    assert half.floating_point_range[0].from_value == 0.0
    assert half.floating_point_range[0].to_value == float('inf')
    assert not descriptor(ParamSpec('y', 1.0, 'y')).floating_point_range


@pytest.mark.parametrize('name,edge,outside', [
    ('num_points', 64, 63), ('num_points', 1_000_000, 1_000_001),
    ('normals_knn', 3, 2), ('normals_knn', 200, 201),
])
def test_pipeline_ranges_match_the_dataclass(name: str, edge: int, outside: int) -> None:
    values = {f'pipeline.{name}': edge}
    assert getattr(dataclass_from_params('pipeline', PipelineConfig, values), name) == edge
    with pytest.raises(ConfigError):
        dataclass_from_params('pipeline', PipelineConfig, {f'pipeline.{name}': outside})


def test_segmenter_parameters_at_runtime() -> None:
    import os

    import rclpy
    from rclpy.parameter import Parameter

    from moransac_ros.segmenter import SegmenterNode

    rclpy.init(args=['segmenter', '--ros-args', '-p', 'method:=ransac', '-p',
                     'pipeline.num_points:=4000'], domain_id=10 + (os.getpid() * 7 + 50) % 90)
    node = SegmenterNode()
    try:
        assert node._pipeline.num_points == 4000
        results = node.set_parameters([Parameter('pipeline.num_points', value=5000)])
        assert results[0].successful and node._pipeline.num_points == 5000
        results = node.set_parameters([Parameter('pipeline.num_points', value=10)])
        assert not results[0].successful and node._pipeline.num_points == 5000
        results = node.set_parameters([Parameter('sync.tolerance_s', value=0.01)])
        assert results[0].successful and node._pairer.tolerance_ns == 10_000_000
        assert not node.set_parameters([Parameter('method', value='ops')])[0].successful
    finally:
        node.close()
        node.destroy_node()
        rclpy.try_shutdown()


def test_segmenter_builds_the_learned_merge_its_parameters_name() -> None:
    import os

    import rclpy

    from moransac_ros.segmenter import SegmenterNode

    rclpy.init(args=['segmenter', '--ros-args', '-p', 'method:=fps-postprocess', '-p',
                     'pair_join.enabled:=always', '-p', 'pair_join.part_probability:=0.3',
                     '-p', 'pipeline.num_points:=4000'],
               domain_id=10 + (os.getpid() * 11 + 30) % 90)
    node = SegmenterNode()
    try:
        join = node._segmenter.config.pair_join  # type: ignore[attr-defined]
        assert join.enabled is True and join.part_probability == 0.3
        assert join.active(uses_network=False)
    finally:
        node.close()
        node.destroy_node()
        rclpy.try_shutdown()
