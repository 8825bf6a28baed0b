"""The grasp benchmark's rounds, counting rules, determinism, tables and command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from moransac_core.cli import build_parser, main
from moransac_core.commands.grasp_bench import build_rows, mixes_to_run
from moransac_core.errors import ConfigError
from moransac_core.grasp_bench.pickers import (
    LabelPicker,
    NormalStdPicker,
    Pick,
    PickResult,
    centroid_rule,
    ground_truth_source,
)
from moransac_core.grasp_bench.protocol import (
    Attempt,
    BenchReport,
    BenchRow,
    FrameCache,
    ProtocolConfig,
    RoundOutcome,
    RowResult,
    run_benchmark,
    run_round,
)
from moransac_core.grasp_bench.report import (
    cell,
    markdown,
    plot_rates,
    report_from_json,
    table_ii,
    table_iii,
)
from moransac_core.grasp_bench.report import write_json as write_report
from moransac_core.grasp_bench.scenes import BenchSceneConfig, scene_from_objects
from moransac_core.synthetic import SyntheticConfig
from moransac_core.synthetic.objects import SceneObject
from moransac_core.synthetic.poses import look_at, make_transform

SMALL = SyntheticConfig(kind='mixed', wall_probability=0.0, image_width_px=160,
                        image_height_px=120, fx_px=153.75, fy_px=153.75, cx_px=80.0,
                        cy_px=60.0)
GREY = (0.6, 0.5, 0.4)


def _box(x: float, y: float, size: tuple[float, float, float]) -> SceneObject:
    return SceneObject(0, 'box', size, make_transform(np.eye(3), np.array([x, y, 0.0])), GREY)


def _simple_scene():
    """Three separate boxes and an upright can, seen from 0.55 m straight above."""
    scene = scene_from_objects([
        _box(-0.1, -0.06, (0.09, 0.08, 0.06)), _box(0.1, -0.06, (0.10, 0.07, 0.09)),
        _box(-0.08, 0.09, (0.08, 0.08, 0.04)),
        SceneObject(0, 'cylinder', (0.04, 0.12),
                    make_transform(np.eye(3), np.array([0.1, 0.09, 0.0])), GREY),
    ])
    T = look_at(np.array([0.0, -0.02, 0.55]), np.zeros(3), np.array([0.0, 1.0, 0.0]))
    return scene, T


def _config(**kwargs) -> ProtocolConfig:
    return ProtocolConfig(synthetic=SMALL, **kwargs)


def on_the_table(frame, key) -> PickResult:
    """Aims at a table spot far from every object (camera frame, straight below)."""
    point = np.array([0.25, 0.2, 0.55])
    return PickResult(Pick(point, np.array([0.0, 0.0, -1.0])))


def no_target(frame, key) -> PickResult:
    return PickResult(None, 'nothing found')


def test_a_picker_that_always_misses_clears_nothing():
    scene, T = _simple_scene()
    outcome = run_round(on_the_table, scene, T, 0, _config())
    assert outcome.cleared == []
    assert len(outcome.attempts) == 2 * 4  # two misses in a row remove one object by hand
    assert sorted(outcome.by_hand) == [1, 2, 3, 4]
    assert outcome.by_hand[0] == 4  # the can (12 cm) is the topmost object
    assert {a.reason for a in outcome.attempts} == {'missed: table'}
    assert all(a.group == 'none' and not a.sealed for a in outcome.attempts)
    assert not outcome.capped
    counts = RowResult('miss', '', [outcome]).counts()
    assert counts['overall'] == dict(successes=0, attempts=8, cleared=0, objects=4)
    assert counts['plane']['attempts'] == 0 and counts['plane']['objects'] == 3


def test_no_target_counts_as_a_failed_attempt_on_no_object():
    scene, T = _simple_scene()
    outcome = run_round(no_target, scene, T, 0, _config())
    assert len(outcome.attempts) == 8
    assert all(a.reason == 'no target: nothing found' for a in outcome.attempts)


def test_an_object_failed_twice_is_removed_by_hand():
    scene, T = _simple_scene()
    R, t = T[:3, :3], T[:3, 3]

    def edge_of_box_one(frame, key) -> PickResult:
        # the -x edge of box 1, straight down: the rim hangs off the edge every time
        point_world = np.array([-0.1 - 0.045 + 0.005, -0.06, 0.06])
        return PickResult(Pick(R.T @ (point_world - t), R.T @ np.array([0.0, 0.0, 1.0])))

    outcome = run_round(edge_of_box_one, scene, T, 0, _config())
    first = outcome.attempts[:2]
    assert [a.object_id for a in first] == [1, 1]
    assert [a.reason for a in first] == ['rim off the edge'] * 2
    assert first[0].removed_by_hand == () and first[1].removed_by_hand == (1,)
    assert first[0].group == 'plane'
    # then the spot is empty table: the other three go by hand two misses each
    assert len(outcome.attempts) == 2 + 2 * 3 and outcome.cleared == []


def test_the_ground_truth_picker_clears_a_simple_scene():
    scene, T = _simple_scene()
    picker = LabelPicker(ground_truth_source(), centroid_rule)
    outcome = run_round(picker, scene, T, 0, _config())
    assert sorted(outcome.cleared) == [1, 2, 3, 4]
    assert len(outcome.attempts) == 4 and all(a.sealed for a in outcome.attempts)
    assert outcome.cleared[0] == 4  # the highest centroid first: the can's top
    counts = RowResult('gt', '', [outcome]).counts()
    assert counts['curved'] == dict(successes=1, attempts=1, cleared=1, objects=1)


def test_every_row_sees_the_same_frames():
    seen: dict[str, list[float]] = {'a': [], 'b': []}

    def recorder(name):
        def picker(frame, key) -> PickResult:
            seen[name].append(float(frame.depth_m.sum()))
            return PickResult(None, 'recording')
        return picker

    scene, T = _simple_scene()
    config = _config()
    frames = FrameCache()
    run_round(recorder('a'), scene, T, 0, config, frames)
    run_round(recorder('b'), scene, T, 0, config, FrameCache())  # rendered again
    assert seen['a'] == seen['b'] and len(seen['a']) == 8
    assert len(set(seen['a'])) > 1  # new noise for every attempt


@pytest.fixture(scope='module')
def tiny_report() -> BenchReport:
    config = ProtocolConfig(rounds=1, seed=2, synthetic=SMALL,
                            scene=BenchSceneConfig(n_boxes=2, n_cylinders=1))
    rows = [BenchRow('ground-truth', 'centroid', LabelPicker(ground_truth_source(),
                                                             centroid_rule)),
            BenchRow('suctionnet-normal-std', '', NormalStdPicker())]
    return run_benchmark(rows, config)


def _without_seconds(data):
    if isinstance(data, dict):
        return {k: _without_seconds(v) for k, v in data.items() if 'seconds' not in k}
    if isinstance(data, list):
        return [_without_seconds(v) for v in data]
    return data


def test_the_benchmark_is_deterministic(tiny_report):
    config = tiny_report.config
    rows = [BenchRow('ground-truth', 'centroid', LabelPicker(ground_truth_source(),
                                                             centroid_rule)),
            BenchRow('suctionnet-normal-std', '', NormalStdPicker())]
    again = run_benchmark(rows, config)
    assert _without_seconds(again.to_json()) == _without_seconds(tiny_report.to_json())
    counts = tiny_report.rows[0].counts()['overall']
    assert counts['objects'] == 3 and counts['attempts'] >= 1


def test_cells_and_tables():
    assert cell(38, 53) == '0.717 (38 / 53)'
    assert cell(0, 0) == '- (0 / 0)'
    sealed = Attempt(0, 0, 1, 'plane', True, 'sealed')
    failed = Attempt(0, 1, 2, 'curved', False, 'surface too curved', (2,))
    missed = Attempt(0, 2, 0, 'none', False, 'missed: table')
    row = RowResult('mo-ransac', 'seal_aware', [
        RoundOutcome(0, {1: 'plane', 2: 'curved', 3: 'plane'}, cleared=[1], by_hand=[2, 3],
                     attempts=[sealed, failed, missed])])
    baseline = RowResult('suctionnet-normal-std', '', [
        RoundOutcome(0, {1: 'plane'}, by_hand=[1], attempts=[missed, missed])])
    report = BenchReport(ProtocolConfig(rounds=1), [row, baseline])
    lines = table_ii(report).splitlines()
    assert lines[0].startswith('| Method | Strategy | Plane S | Plane C | Curved S')
    assert lines[2] == ('| mo-ransac | seal_aware | 1.000 (1 / 1) | 0.500 (1 / 2) | '
                        '0.000 (0 / 1) | 0.000 (0 / 1) | 0.333 (1 / 3) | 0.333 (1 / 3) |')
    assert lines[3].startswith('| suctionnet-normal-std | - | - (0 / 0) | 0.000 (0 / 1) |')
    third = table_iii(report).splitlines()
    assert third[2] == ('| SuctionNet-1Billion normal-STD baseline | 0.000 (0 / 2) | '
                        '0.000 (0 / 1) |')
    assert third[3] == '| mo-ransac / seal_aware | 0.333 (1 / 3) | 0.333 (1 / 3) |'
    assert table_iii(BenchReport(ProtocolConfig(rounds=1), [])) == ''
    assert 'surface too curved 1' in markdown(report)


def test_json_and_plot(tiny_report, tmp_path):
    path = write_report(tiny_report, tmp_path / 'out' / 'bench.json')
    data = json.loads(path.read_text())
    assert data['settings']['boxes'] == 2 and data['settings']['cup']['radius_m'] == 0.015
    first = data['rows'][0]
    assert first['counts'] == tiny_report.rows[0].counts()
    assert len(first['rounds'][0]['attempts']) == len(tiny_report.rows[0].rounds[0].attempts)
    again = report_from_json(data)
    assert markdown(again) == markdown(tiny_report)
    assert _without_seconds(again.to_json()) == _without_seconds(tiny_report.to_json())
    png = plot_rates(tiny_report, tmp_path / 'plot.png')
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_rows_per_method_and_strategy():
    rows = build_rows(['ground-truth', 'suctionnet-normal-std', 'ransac'],
                      ['highest_centroid', 'seal_aware'], 0.015, 4096)
    assert [r.name for r in rows] == [
        'ground-truth / highest_centroid', 'ground-truth / seal_aware', 'suctionnet-normal-std',
        'ransac / highest_centroid', 'ransac / seal_aware']
    # both strategies of a method share one label source (one segmentation per frame)
    assert rows[3].picker.source is rows[4].picker.source
    with pytest.raises(ConfigError, match='unknown method'):
        build_rows(['nope'], ['seal_aware'], 0.015, 4096)


@pytest.mark.parametrize(('argv', 'message'), [
    (['--methods', 'mo-ransac,nope'], "unknown method 'nope'"),
    (['--strategies', 'random'], "unknown strategy 'random'"),
    (['--cup-radius-m', '-0.01'], 'radius_m'),
    (['--boxes', '0', '--cylinders', '0'], 'n_boxes'),
])
def test_command_line_errors_are_one_line(capsys, argv, message):
    assert main(['grasp-bench', *argv, '--quiet']) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith('moransac grasp-bench: ') and message in err
    assert len(err.splitlines()) == 1


def test_the_command_line_takes_a_scene_mix(capsys):
    parser = build_parser()
    assert parser.parse_args(['grasp-bench']).mix == 'standard'
    for mix in ('standard', 'hard', 'both'):
        assert parser.parse_args(['grasp-bench', '--mix', mix]).mix == mix
    with pytest.raises(SystemExit):
        parser.parse_args(['grasp-bench', '--mix', 'easy'])
    assert 'invalid choice' in capsys.readouterr().err
    assert mixes_to_run('both') == ('hard', 'standard')
    assert mixes_to_run('hard') == ('hard',)
    with pytest.raises(ConfigError, match='unknown mix'):
        mixes_to_run('easy')


def test_the_mix_is_in_the_heading_and_the_json(tmp_path):
    standard = BenchReport(ProtocolConfig(rounds=1), [])
    hard = BenchReport(ProtocolConfig(rounds=1, scene=BenchSceneConfig(mix='hard')), [])
    assert 'mix' not in markdown(standard).splitlines()[0]  # today's heading, unchanged
    assert 'hard scene mix' in markdown(hard).splitlines()[0]
    data = json.loads(write_report(hard, tmp_path / 'hard.json').read_text())
    assert data['settings']['mix'] == 'hard'
    assert report_from_json(data).config.scene.mix == 'hard'
    del data['settings']['mix']  # a file written before the mix was recorded
    assert report_from_json(data).config.scene.mix == 'standard'


def test_both_mixes_print_two_labelled_tables_hard_first(capsys, tmp_path):
    argv = ['grasp-bench', '--rounds', '1', '--boxes', '1', '--cylinders', '0', '--methods',
            'ground-truth', '--strategies', 'highest_centroid', '--mix', 'both', '--quiet',
            '--json', str(tmp_path / 'bench.json')]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert out.index('## Hard scene mix') < out.index('## Standard scene mix')
    assert out.count('| ground-truth | highest_centroid |') == 2
    hard = json.loads((tmp_path / 'bench-hard.json').read_text())
    standard = json.loads((tmp_path / 'bench-standard.json').read_text())
    assert (hard['settings']['mix'], standard['settings']['mix']) == ('hard', 'standard')
    assert not (tmp_path / 'bench.json').exists()


def test_protocol_config_is_validated():
    with pytest.raises(ConfigError, match='rounds'):
        ProtocolConfig(rounds=0)
    with pytest.raises(ConfigError, match='failures_before_hand_removal'):
        ProtocolConfig(failures_before_hand_removal=0)
