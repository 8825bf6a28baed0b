"""
Bad command-line input to ``moransac``, run in-process through ``moransac_core.cli.main``
(the subprocess runs are in test_cli.py): one line on stderr, exit 2 for a bad argument or
file, 1 for a batch with bad items, never a traceback (see docs/BAD_INPUT.md).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import analytic_frame
from helpers import run_cli as run

from moransac_core.io.frames import save_frame

WEIGHTS = Path(__file__).resolve().parents[1] / 'moransac_core' / 'weights'


@pytest.fixture(scope='module')
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp('cli')
    good = save_frame(root / 'good.npz', analytic_frame(60, 80))
    truncated = root / 'truncated.npz'
    truncated.write_bytes(good.read_bytes()[:300])
    binary = root / 'binary.yaml'
    binary.write_bytes(bytes(range(256)))
    plain = root / 'plain.txt'
    plain.write_text('not json')
    (root / 'folder.npz').mkdir()
    return {'good': good, 'truncated': truncated, 'binary': binary, 'plain': plain,
            'folder': root / 'folder.npz', 'root': root}


@pytest.mark.parametrize('args, status, text', [
    (['segment', '{good}', '--method', 'nope', '--out', '{root}/o'], 2, 'invalid choice'),
    (['segment', '{good}', '--method', 'ops', '--out', '{root}/o', '--num-points', 'abc'], 2,
     "expected a positive integer, got 'abc'"),
    (['segment', '{good}', '--method', 'ops', '--out', '{root}/o', '--num-points', '-5'], 2,
     'expected a positive integer, got -5'),
    (['segment', '{good}', '--method', 'ops', '--out', '{root}/o', '--sample-seed', '-1'], 2,
     'seed must be a non-negative int'),
    (['eval', '--synthetic', '1', '--methods', 'nope'], 2, "unknown method 'nope'"),
    (['eval', '--synthetic', '1', '--methods', 'ops', '--voxel', 'a,b'], 2,
     'expected comma-separated numbers'),
    (['eval', '--synthetic', '1', '--methods', 'ops', '--voxel', '-1', '--quiet'], 2,
     'voxel_m must be finite and >= 0'),
    (['eval', '--frames', '{root}/nothing', '--methods', 'ops'], 2, 'no such file or directory'),
    (['eval', '--synthetic', '1', '--methods', 'ops', '--quiet', '--include', '{plain}'], 2,
     '--include'),
    (['train', '--config', '{root}/nothing.yaml'], 2, 'cannot read the training config'),
    (['train', '--config', '{binary}'], 2, 'not a text (UTF-8) YAML file'),
    (['grasp'], 2, 'give either a FRAME file or --serve'),
    (['grasp', '{good}', '--method', 'ops', '--cup-radius-m', 'nan'], 2,
     'cup_radius_m must be a number in (0.0, 0.5]'),
    (['grasp', '{good}', '--method', 'ops', '--strategy', 'best'], 2, 'invalid choice'),
    (['bench', 'merge', '--sizes', 'abc'], 2, '--sizes must be integers'),
    (['synth', '--n', '0', '--out', '{root}/s'], 2, 'expected a positive integer, got 0'),
    (['demo', '--frames', '{root}/nothing', '--out', '{root}/demo'], 2,
     'no such file or directory'),
    (['grasp-bench', '--rounds', 'x'], 2, "expected a positive integer, got 'x'"),
])
def test_bad_arguments_give_one_error_line(files: dict, args: list[str], status: int,
                                           text: str) -> None:
    code, err, _ = run(*(a.format(**files) for a in args))
    assert code == status, err
    assert 'Traceback' not in err
    last = err.strip().splitlines()[-1]  # argparse prints its usage first
    assert text in last, err


def test_segment_batch_reports_each_bad_item_and_goes_on(files: dict) -> None:
    out = files['root'] / 'seg'
    code, err, _ = run('segment', str(files['folder']), str(files['truncated']),
                       str(files['good']), '--method', 'ops', '--num-points', '4000',
                       '--out', str(out), '--quiet')
    assert code == 1 and 'Traceback' not in err
    lines = err.strip().splitlines()
    # A folder is read as a dataset (PNG pairs, .npz files): this empty one has no layout.
    assert any(str(files['folder']) in line and 'no recognised layout' in line
               for line in lines)
    assert any(str(files['truncated']) in line and 'not a readable' in line for line in lines)
    assert (out / 'good.npz').is_file()


def test_mo_ransac_with_the_other_variants_weights(files: dict) -> None:
    weights = WEIGHTS / 'dpc_depth.pt'
    if not weights.is_file():
        pytest.skip('no shipped depth weights')
    code, err, _ = run('segment', str(files['good']), '--method', 'mo-ransac', '--weights',
                       str(weights), '--out', str(files['root'] / 'o5'))
    assert code == 2 and err.count('\n') == 1
    assert "takes 6-D points, variant 'rgbd' needs 9-D" in err


def test_grasp_of_a_missing_frame_answers_ok_false(files: dict) -> None:
    code, err, out = run('grasp', str(files['root'] / 'absent.npz'), '--method', 'ops')
    assert code == 1 and 'Traceback' not in err
    answer = json.loads(out)
    assert answer['ok'] is False and 'no such file' in answer['reason']


def test_serve_answers_every_bad_line_and_goes_on(files: dict) -> None:
    from moransac_core.grasp import GraspConfig
    from moransac_core.grasp.service import GraspService, serve
    from moransac_core.inference.frame import PipelineConfig

    service = GraspService('ransac', GraspConfig(), PipelineConfig(num_points=4000))
    lines = ['not json', '[1, 2]', '{"frame": 5}', '{"picture": "a.npz"}', '',
             json.dumps({'frame': str(files['root'] / 'absent.npz')}),
             json.dumps({'frame': str(files['truncated'])}),
             json.dumps({'frame': str(files['folder'])}),
             '{"frame": "' + '\udcff' + '"}',
             json.dumps({'frame': str(files['good'])})]
    out: list[str] = []
    assert serve(service, lines, out.append) == len(lines) - 1  # the blank line is skipped
    replies = [json.loads(line) for line in out]
    assert all(line.endswith('\n') and line.count('\n') == 1 for line in out)
    reasons = [r.get('reason', '') for r in replies[:-1]]
    assert [r['ok'] for r in replies] == [False] * 8 + [True]
    assert 'not a JSON object' in reasons[0]
    assert all('a request is {"frame"' in r for r in reasons[1:4])
    assert 'no such file' in reasons[4] and 'not a readable' in reasons[5]
    assert 'is a directory' in reasons[6]
    assert not any(r.startswith('internal error') for r in reasons[:7]), reasons


@pytest.mark.parametrize('command', [
    ['segment', '{good}', '--method', 'ops', '--num-points', '4000', '--quiet', '--out'],
    ['synth', '--n', '1', '--out'],
])
def test_out_that_is_a_file(files: dict, command: list[str]) -> None:
    code, err, _ = run(*(a.format(**files) for a in command), str(files['plain']))
    assert code == 2 and str(files['plain']) in err


def test_frame_with_nan_k_in_a_batch(files: dict) -> None:
    frame = analytic_frame(60, 80)
    path = files['root'] / 'nan_k.npz'
    np.savez(path, rgb=frame.rgb, depth=frame.depth_m, K=np.full((3, 3), np.nan))
    code, err, _ = run('segment', str(path), str(files['good']), '--method', 'ops',
                       '--num-points', '4000', '--out', str(files['root'] / 'o6'), '--quiet')
    assert code == 1 and 'K must be a finite (3, 3) matrix' in err and 'Traceback' not in err
