"""
Field limits declared once (``config_checks.limited``): the dataclass checks them, the ROS
descriptors show them, and every default satisfies its own limits.
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from moransac_core.calibration.charuco import BoardSpec
from moransac_core.config_checks import LIMITS, Limits, check_limits, field_limits
from moransac_core.errors import ConfigError
from moransac_core.grasp import GraspConfig
from moransac_core.inference.frame import PipelineConfig
from moransac_core.inference.merge import MergeConfig
from moransac_core.robot.config import PickConfig, RobotConfig
from moransac_core.robot.frames import FramesConfig

LIMITED = (PipelineConfig, MergeConfig, GraspConfig, FramesConfig, BoardSpec, RobotConfig,
           PickConfig)


def test_limits_accept_their_bounds_and_say_their_rule() -> None:
    closed = Limits(64, 1_000_000, integer=True)
    assert closed.accepts(64) and closed.accepts(1_000_000)
    assert not closed.accepts(63) and not closed.accepts(64.0) and not closed.accepts(True)
    assert closed.rule() == 'an int in [64, 1000000]'
    fraction = Limits(0.0, 1.0, low_open=True, high_open=True)
    assert fraction.accepts(0.5) and not fraction.accepts(0.0) and not fraction.accepts(1.0)
    assert not fraction.accepts(math.nan) and fraction.rule() == 'a number in (0.0, 1.0)'
    positive = Limits(0.0, low_open=True)
    assert positive.accepts(1e9) and not positive.accepts(math.inf)
    assert positive.rule() == 'a finite number > 0.0'
    choice = Limits(choices=('a', 'b'))
    assert choice.accepts('a') and not choice.accepts('c') and choice.rule() == "one of 'a', 'b'"


@pytest.mark.parametrize('cls', LIMITED)
def test_every_default_satisfies_its_limits(cls: type) -> None:
    defaults = cls()
    check_limits(defaults)
    limited = [f for f in dataclasses.fields(cls) if LIMITS in f.metadata]
    assert limited, f'{cls.__name__} declares no limits'
    for item in limited:
        assert item.metadata[LIMITS].accepts(getattr(defaults, item.name)), item.name


@pytest.mark.parametrize(('cls', 'name', 'value'), [
    (PipelineConfig, 'num_points', 63), (PipelineConfig, 'seed', -1),
    (MergeConfig, 'min_plane_fraction', 1.0), (MergeConfig, 'graph_neighbours', 1001),
    (GraspConfig, 'cup_radius_m', 0.6), (GraspConfig, 'strategy', 'best'),
    (FramesConfig, 'tf_publish_hz', 0.0), (RobotConfig, 'backend', 'ros'),
    (PickConfig, 'contact', 'glue'), (BoardSpec, 'squares_x', 1),
])
def test_a_value_out_of_its_limits_is_one_config_error(cls: type, name: str,
                                                       value: object) -> None:
    with pytest.raises(ConfigError) as error:
        cls(**{name: value})
    assert str(error.value) == (f'{cls.__name__}.{name} must be '
                                f'{field_limits(cls, name).rule()}, got {value!r}')


def test_ros_descriptors_show_the_dataclass_limits() -> None:
    from moransac_ros.grasp_planner import grasp_planner_specs
    from moransac_ros.params import descriptor
    from moransac_ros.segmenter import segmenter_specs

    specs = {s.name: s for s in segmenter_specs() + grasp_planner_specs()}
    groups = {'pipeline': PipelineConfig, 'merge': MergeConfig, 'target': GraspConfig,
              'frames': FramesConfig, 'robot': RobotConfig, 'pick': PickConfig}
    checked = 0
    for name, spec in specs.items():
        prefix, _, field = name.partition('.')
        limits = field_limits(groups[prefix], field) if prefix in groups else None
        if limits is None:
            continue
        checked += 1
        described = descriptor(spec)
        if limits.choices:
            assert described.additional_constraints == f'One of: {", ".join(limits.choices)}'
            continue
        ranges = list(described.integer_range) + list(described.floating_point_range)
        if limits.low is not None and limits.high is not None:
            assert (ranges[0].from_value, ranges[0].to_value) == (limits.low, limits.high)
        if limits.low_open or limits.high_open:
            assert described.additional_constraints.lower() == limits.rule().lower(), name
    assert checked >= 20
