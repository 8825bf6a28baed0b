"""The `moransac` command line, end to end, with good and bad input."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import analytic_frame

from moransac_core.evaluation.planes import PLANE_METRICS
from moransac_core.io.frames import load_frame, save_frame

ROOT = Path(__file__).resolve().parents[1]


def moransac(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'moransac_core.cli', *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


@pytest.fixture
def frame_files(tmp_path: Path) -> dict[str, Path]:
    good = analytic_frame()
    files = {'good_a': save_frame(tmp_path / 'in' / 'a.npz', good)}
    good.depth_m = good.depth_m * 1.1
    files['good_b'] = save_frame(tmp_path / 'in' / 'b.npz', good)
    no_k = tmp_path / 'in' / 'no_k.npz'
    np.savez(no_k, rgb=good.rgb, depth=good.depth_m)
    truncated = tmp_path / 'in' / 'truncated.npz'
    truncated.write_bytes(files['good_a'].read_bytes()[:200])
    zeros = tmp_path / 'in' / 'zeros.npz'
    np.savez(zeros, rgb=good.rgb, depth=np.zeros_like(good.depth_m), K=good.K)
    files.update(no_k=no_k, truncated=truncated, zeros=zeros,
                 missing=tmp_path / 'in' / 'missing.npz')
    return files


def test_segment_writes_good_frames_and_reports_each_bad_one(frame_files, tmp_path) -> None:
    out = tmp_path / 'out'
    done = moransac('segment', *map(str, frame_files.values()), '--method', 'ops',
                    '--out', str(out), '--num-points', '16000', '--overlay')
    assert done.returncode == 1
    errors = done.stderr.strip().splitlines()
    assert 'Traceback' not in done.stderr
    for bad, problem in (('no_k', "missing key 'K'"), ('truncated', 'not a readable'),
                         ('zeros', 'no valid pixel'), ('missing', 'no such file')):
        lines = [line for line in errors if f'{bad}.npz' in line]
        assert len(lines) == 1 and problem in lines[0], (bad, errors)
    assert sorted(p.name for p in out.glob('*.npz')) == ['a.npz', 'b.npz']
    assert (out / 'a.png').is_file()
    with np.load(out / 'a.npz') as result:
        labels, planes, seconds = result['labels'], result['planes'], float(result['seconds'])
    assert labels.shape == (120, 160) and labels.dtype == np.int32
    assert planes.shape == (labels.max(), 4) and planes.dtype == np.float64
    np.testing.assert_allclose(np.linalg.norm(planes[:, :3], axis=1), 1, atol=1e-6)
    assert 0 < seconds < 60
    truth = analytic_frame().labels
    for label in (1, 2, 3):  # each true plane is mostly one cluster (ops gets this scene right)
        values, counts = np.unique(labels[truth == label], return_counts=True)
        assert counts.max() / counts.sum() > 0.9 and values[counts.argmax()] > 0


def test_mo_ransac_without_weights_is_one_clear_line(frame_files, tmp_path) -> None:
    missing = tmp_path / 'no_such_weights.pt'
    done = moransac('segment', str(frame_files['good_a']), '--out', str(tmp_path / 'o'),
                    '--method', 'mo-ransac', '--weights', str(missing))
    assert done.returncode == 2
    assert done.stderr.count('\n') == 1 and 'mo-ransac' in done.stderr
    assert str(missing) in done.stderr
    assert not (tmp_path / 'o').exists()


def test_unknown_method_is_rejected_by_argparse(frame_files, tmp_path) -> None:
    done = moransac('segment', str(frame_files['good_a']), '--method', 'nope', '--out',
                    str(tmp_path))
    assert done.returncode == 2 and 'invalid choice' in done.stderr


def test_synth_then_eval_on_the_folder(tmp_path) -> None:
    done = moransac('synth', '--n', '2', '--seed', '3', '--out', str(tmp_path / 'syn'))
    assert done.returncode == 0, done.stderr
    files = sorted((tmp_path / 'syn').glob('*.npz'))
    assert len(files) == 2
    assert all(load_frame(f).labels is not None for f in files)
    unlabelled = analytic_frame()
    unlabelled.labels = None
    save_frame(tmp_path / 'syn' / 'zz_unlabelled.npz', unlabelled)
    report = tmp_path / 'eval.json'
    done = moransac('eval', '--frames', str(tmp_path / 'syn'), '--methods', 'ransac,ops',
                    '--voxel', '0.005,0.01', '--json', str(report), '--num-points', '8000',
                    '--plot', str(tmp_path / 'sweep.png'))
    assert done.returncode == 1  # the unlabelled frame is reported, the others scored
    assert 'zz_unlabelled' in done.stderr and 'no ground-truth labels' in done.stderr
    # Per voxel size, the scene-level table and the plane-level (EVOPS) one.
    assert done.stdout.count('| ransac |') == 4 and done.stdout.count('| ops |') == 4
    assert done.stdout.count('Plane level (EVOPS') == 2
    assert (tmp_path / 'sweep.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    data = json.loads(report.read_text())
    assert len(data['frames']) == 2
    for voxel in ('0.005', '0.01'):
        for method in ('ransac', 'ops'):
            summary = data['summary'][voxel][method]
            assert 0 <= summary['ri'] <= 1 and 0 <= summary['sc'] <= 1 and summary['voi'] >= 0
            assert all(0 <= summary[key] <= 1 for key in PLANE_METRICS)
            assert len(data['per_frame'][method][voxel]) == 2


def test_eval_synthetic_in_memory(tmp_path) -> None:
    done = moransac('eval', '--synthetic', '2', '--seed', '9', '--methods', 'ransac',
                    '--num-points', '6000', '--quiet')
    assert done.returncode == 0, done.stderr
    assert '| ransac |' in done.stdout and 'VOI' in done.stdout
    # All frames, then the dense one (index 0 of a series), each scene- and plane-level.
    assert 'Voxel 5 mm, 2 frames' in done.stdout and 'Voxel 5 mm, 1 dense frames' in done.stdout
    assert done.stdout.count('| ransac |') == 4


def test_eval_learned_merge_switch_names_what_ran(tmp_path) -> None:
    report = tmp_path / 'eval.json'
    done = moransac('eval', '--synthetic', '1', '--seed', '9', '--methods',
                    'fps-postprocess,ransac', '--learned-merge', 'always', '--num-points',
                    '4000', '--quiet', '--json', str(report))
    assert done.returncode == 0, done.stderr
    # The ablation with the learned merge decision is its own row; a baseline is unchanged.
    assert '| fps-postprocess learned-merge=always |' in done.stdout
    assert '| ransac |' in done.stdout
    assert set(json.loads(report.read_text())['per_frame']) == {
        'fps-postprocess learned-merge=always', 'ransac'}


def test_eval_include_adds_an_earlier_reports_methods(tmp_path) -> None:
    common = ('eval', '--synthetic', '1', '--seed', '9', '--num-points', '4000', '--quiet',
              '--voxel', '0.005,0.01')
    first = tmp_path / 'ransac.json'
    assert moransac(*common, '--methods', 'ransac', '--json', str(first)).returncode == 0
    both = tmp_path / 'both.json'
    done = moransac(*common, '--methods', 'ops', '--include', str(first), '--json', str(both),
                    '--plot', str(tmp_path / 'sweep.png'))
    assert done.returncode == 0, done.stderr
    assert '| ransac |' in done.stdout and '| ops |' in done.stdout
    data = json.loads(both.read_text())
    assert set(data['per_frame']) == {'ops', 'ransac'}
    assert data['summary']['0.005']['ransac'] == json.loads(first.read_text())['summary'][
        '0.005']['ransac']
    assert (tmp_path / 'sweep.png').stat().st_size > 0
    other = moransac('eval', '--synthetic', '1', '--seed', '9', '--num-points', '4000',
                     '--quiet', '--voxel', '0.02', '--methods', 'ops', '--include', str(first))
    assert other.returncode == 2 and other.stderr.count('\n') == 1
    assert 'no scores at voxel' in other.stderr


def test_demo_writes_overlays_and_summary(tmp_path) -> None:
    lab = tmp_path / 'lab'
    lab.mkdir()
    for name in ('0000-color.png', '0000-depth.png', 'camera_params.json'):
        shutil.copy(ROOT / 'data' / 'lab_tabletop' / name, lab / name)
    out = tmp_path / 'demo'
    done = moransac('demo', '--frames', str(lab), '--out', str(out))
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / 'summary.json').read_text())
    assert [row['frame'] for row in summary['frames']] == ['0000']
    row = summary['frames'][0]
    assert row['planes'] >= 3 and row['coverage'] > 0.5
    assert (out / '0000.png').is_file() and '0000.png' in (out / 'summary.md').read_text()
