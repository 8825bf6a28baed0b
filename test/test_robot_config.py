"""Robot configuration: defaults, validation, and the YAML loader's one-line errors."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from moransac_core.errors import ConfigError
from moransac_core.robot import (
    HandEye,
    PickConfig,
    RobotConfig,
    RobotSetup,
    SafetyConfig,
    load_robot_config,
)

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'robot.yaml'


def test_shipped_yaml_equals_the_defaults() -> None:
    assert load_robot_config(CONFIG) == RobotSetup()
    values = yaml.safe_load(CONFIG.read_text())
    # Keyed /** so that a namespaced or renamed node reads it (a node name would not match).
    assert values == {'/**': {'ros__parameters': RobotSetup().to_dict()}}


def test_defaults_are_safe() -> None:
    setup = RobotSetup()
    assert setup.driver.dry_run is True and setup.driver.backend == 'sim'
    assert setup.hand_eye.calibrated is False


def test_every_field_is_a_scalar_or_a_float_tuple() -> None:
    tree = RobotSetup().to_dict()
    assert tree.pop('dry_run') is True
    for section in tree.values():
        for value in section.values():
            assert isinstance(value, (bool, int, float, str)) or all(
                type(v) is float for v in value)


def test_lists_become_float_tuples_and_round_trip() -> None:
    safety = SafetyConfig(workspace_min_m=[0, -1, 0], workspace_max_m=[1, 1, 1])
    assert safety.workspace_min_m == (0.0, -1.0, 0.0)
    assert all(type(v) is float for v in safety.workspace_min_m)
    setup = RobotSetup(safety=safety, pick=PickConfig(observe_pose=[0.5, 0, 0.4, 3.14, 0, 0]))
    assert RobotSetup.from_dict(setup.to_dict()) == setup


@pytest.mark.parametrize('make, message', [
    (lambda: RobotConfig(backend='ros'), "RobotConfig.backend must be one of 'sim', 'ur_rtde'"),
    (lambda: RobotConfig(dry_run='no'), 'RobotConfig.dry_run must be true or false'),
    (lambda: RobotConfig(ip=''), 'RobotConfig.ip'),
    (lambda: RobotConfig(connect_timeout_s=0), 'RobotConfig.connect_timeout_s'),
    (lambda: RobotConfig(suction_output_index=8), 'an int in [0, 7] for a standard output'),
    (lambda: RobotConfig(suction_output='tool', suction_output_index=2),
     'an int in [0, 1] for a tool output'),
    (lambda: RobotConfig(vacuum_input='analog', vacuum_input_index=2),
     'an int in [0, 1] for a analog input'),
    (lambda: RobotConfig(vacuum_input='pressure'), 'RobotConfig.vacuum_input'),
    (lambda: RobotConfig(ur_cap_port=70000), 'RobotConfig.ur_cap_port'),
    (lambda: SafetyConfig(workspace_min_m=(0, 0, 0), workspace_max_m=(1, -1, 1)),
     'SafetyConfig.workspace_max_m must be above workspace_min_m'),
    (lambda: SafetyConfig(workspace_min_m=(0, 0)), 'SafetyConfig.workspace_min_m must be 3'),
    (lambda: SafetyConfig(max_speed_m_s=2.0), 'SafetyConfig.max_speed_m_s'),
    (lambda: PickConfig(place_pose=(0, 0, 0, 0, 0, float('nan'))), 'PickConfig.place_pose'),
    (lambda: PickConfig(push_depth_m=0.1), 'PickConfig.push_depth_m'),
    (lambda: HandEye(quaternion_xyzw=(0, 0, 0, 2)), 'HandEye.quaternion_xyzw must be a unit'),
    (lambda: HandEye(translation_m=(0, 0, 1.0)), 'HandEye.translation_m'),
    (lambda: RobotSetup(pick=PickConfig(move_speed_m_s=0.5)),
     'pick.move_speed_m_s: speed 0.5 m/s is 0.25 m/s over the cap'),
    (lambda: RobotSetup(pick=PickConfig(accel_m_s2=2.0)), 'acceleration 2.0 m/s^2'),
    (lambda: RobotSetup(pick=PickConfig(observe_pose=(0.45, 0, 0.6, 3.14159, 0, 0))),
     'pick.observe_pose: z = 0.6000 m is 0.2000 m above the workspace maximum'),
    (lambda: RobotSetup(pick=PickConfig(place_pose=(0.3, -0.3, 0.2, 0, 0, 0))),
     'pick.place_pose: tool tilted 180.0 deg'),
])
def test_bad_values_raise_one_line(make, message: str) -> None:
    with pytest.raises(ConfigError) as caught:
        make()
    assert message in str(caught.value) and '\n' not in str(caught.value)


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / 'robot.yaml'
    path.write_text(text)
    return path


_HEAD = '/**:\n  ros__parameters:\n'
_EXPECTED = 'expected grasp_planner: or /**: {ros__parameters: ...}'


@pytest.mark.parametrize('text, message', [
    ('robot: [1, 2\n', 'not valid YAML'),
    ('segmenter: {}\n', f"{_EXPECTED}, got ['segmenter']"),
    ('- 1\n', f'{_EXPECTED}, got list'),
    ('grasp_planner: {robot: {}}\n', _EXPECTED),
    ("'/**': {robot: {}}\n", _EXPECTED),
    ("'/**': {ros__parameters: {}}\ngrasp_planner: {ros__parameters: {}}\n",
     f"{_EXPECTED}, got ['/**', 'grasp_planner']"),
    (_HEAD + '    drivers: {}\n', 'unknown key(s) drivers; a robot config takes dry_run, robot'),
    (_HEAD + '    robot: {speed: 1}\n', 'unknown key(s) robot.speed'),
    (_HEAD + '    robot: {dry_run: false}\n', 'robot.dry_run is spelled dry_run, at the top'),
    (_HEAD + '    robot: 3\n', 'robot must be a mapping of RobotConfig fields'),
    (_HEAD + '    dry_run: 0\n', 'robot: RobotConfig.dry_run must be true or false'),
    (_HEAD + '    safety: {max_accel_m_s2: -1}\n',
     'safety: SafetyConfig.max_accel_m_s2 must be a number in (0, 5.0]'),
    (_HEAD + '    hand_eye: {translation_m: [0, 0]}\n', 'HandEye.translation_m must be 3'),
])
def test_loader_rejects_with_one_line_naming_the_file(tmp_path: Path, text: str,
                                                     message: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as caught:
        load_robot_config(path)
    assert str(caught.value).startswith(str(path)) and message in str(caught.value)
    assert '\n' not in str(caught.value)


def test_loader_fills_defaults_and_reads_values(tmp_path: Path) -> None:
    path = _write(tmp_path, _HEAD + '    robot: {backend: ur_rtde, ip: 10.0.0.2}\n    pick:\n')
    setup = load_robot_config(path)
    assert setup.driver.backend == 'ur_rtde' and setup.driver.ip == '10.0.0.2'
    assert setup.driver.dry_run and setup.pick == PickConfig()
    setup = load_robot_config(_write(tmp_path, _HEAD + '    dry_run: false\n'))
    assert setup.driver.dry_run is False and setup.driver.backend == 'sim'


def test_loader_still_reads_the_node_name_key(tmp_path: Path) -> None:
    old = 'grasp_planner:\n  ros__parameters:\n    robot: {ip: 10.0.0.3}\n'
    assert load_robot_config(_write(tmp_path, old)).driver.ip == '10.0.0.3'


def test_loader_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match='cannot read the robot config'):
        load_robot_config(tmp_path / 'nope.yaml')


def test_hand_eye_matrix() -> None:
    T = HandEye(translation_m=(0.01, 0.02, 0.03), quaternion_xyzw=(0, 0, 1, 0)).T_tcp_cam
    assert T[:3, 3].tolist() == [0.01, 0.02, 0.03]
    assert T[:3, :3].round(12).tolist() == [[-1, 0, 0], [0, -1, 0], [0, 0, 1]]


def test_loader_takes_dotted_keys_as_ros_does(tmp_path: Path) -> None:
    path = _write(tmp_path, _HEAD + '    robot.ip: 10.0.0.7\n    robot:\n      backend: ur_rtde\n'
                  '    safety.max_speed_m_s: 0.2\n')
    setup = load_robot_config(path)
    assert (setup.driver.ip, setup.driver.backend) == ('10.0.0.7', 'ur_rtde')
    assert setup.safety.max_speed_m_s == 0.2
