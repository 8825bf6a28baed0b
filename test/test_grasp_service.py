"""`moransac grasp`: one frame, and the JSON-lines service on stdin/stdout."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import analytic_frame

from moransac_core.grasp import GraspConfig
from moransac_core.grasp.service import GraspService, serve
from moransac_core.inference.frame import PipelineConfig
from moransac_core.io.frames import save_frame

ROOT = Path(__file__).resolve().parents[1]
FAST = ('--method', 'fps-postprocess', '--num-points', '4000')
BOX_B_CENTRE = np.array([(122 - 80) * 0.65 / 150, (79.5 - 60) * 0.65 / 150, 0.65])


def moransac(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'moransac_core.cli', *args], cwd=ROOT,
                          input=stdin, capture_output=True, text=True, timeout=300)


@pytest.fixture
def frame_path(tmp_path: Path) -> Path:
    return save_frame(tmp_path / 'a.npz', analytic_frame())


def test_one_frame_prints_one_json_object(frame_path: Path, tmp_path: Path) -> None:
    done = moransac('grasp', str(frame_path), *FAST)
    assert done.returncode == 0, done.stderr
    reply = json.loads(done.stdout)
    assert reply['ok'] is True and reply['strategy'] == 'highest_centroid'
    # Box B's top, the higher one (0.15 m above the table), seen from 0.65 m.
    assert np.allclose(reply['point'], BOX_B_CENTRE, atol=0.01)
    assert np.allclose(reply['normal'], (0, 0, -1), atol=0.02)  # towards the camera
    missing = moransac('grasp', str(tmp_path / 'none.npz'), *FAST)
    assert missing.returncode == 1
    assert json.loads(missing.stdout) == {'ok': False,
                                          'reason': f'{tmp_path / "none.npz"}: no such file'}
    both = moransac('grasp', str(frame_path), '--serve', *FAST)
    assert both.returncode == 2 and 'either a FRAME file or --serve' in both.stderr


def test_serve_answers_every_request_on_its_own_line(frame_path: Path, tmp_path: Path) -> None:
    junk = tmp_path / 'junk.npz'
    junk.write_text('not a frame')
    requests = [json.dumps({'frame': str(frame_path)}), 'not json', '',
                json.dumps({'frame': str(junk)}), json.dumps(['frame']),
                json.dumps({'frame': str(frame_path)})]
    done = moransac('grasp', '--serve', '--strategy', 'seal_aware', *FAST,
                    stdin='\n'.join(requests) + '\n')
    assert done.returncode == 0, done.stderr
    replies = [json.loads(line) for line in done.stdout.splitlines()]
    assert [r['ok'] for r in replies] == [True, False, False, False, True]
    assert 'not a JSON object' in replies[1]['reason']
    assert str(junk) in replies[2]['reason'] and 'request is {"frame"' in replies[3]['reason']
    first, last = replies[0], replies[4]
    assert first['point'] == last['point'] and first['strategy'] == 'seal_aware'
    assert abs(first['point'][2] - 0.65) < 0.005 and np.allclose(first['normal'], (0, 0, -1),
                                                                  atol=0.02)
    assert set(first) >= {'ok', 'point', 'normal', 'cluster'}
    assert 'answered 5 requests' in done.stderr and 'request 1: ok' in done.stderr


def test_the_segmenter_loads_once_and_errors_do_not_end_the_service(
        frame_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import moransac_core.inference.methods as methods

    built = []
    real = methods.make_segmenter
    monkeypatch.setattr(methods, 'make_segmenter',
                        lambda *a, **k: built.append(a) or real(*a, **k))
    service = GraspService('fps-postprocess', GraspConfig(), PipelineConfig(num_points=4000))
    calls = {'n': 0}
    real_answer = service.grasp_path

    def flaky(path: str) -> dict:
        calls['n'] += 1
        if calls['n'] == 1:
            raise RuntimeError('boom')
        return real_answer(path)

    service.grasp_path = flaky
    lines, out = [json.dumps({'frame': str(frame_path)})] * 3, []
    assert serve(service, lines, out.append) == 3
    replies = [json.loads(line) for line in out]
    assert replies[0] == {'ok': False, 'reason': 'internal error: RuntimeError: boom'}
    assert replies[1]['ok'] and replies[2]['ok'] and len(built) == 1
