"""
The hand-labelled lab faces (data/lab_faces): the committed label PNGs are what
scripts/label_lab_faces.py makes of faces.json (to a pixel in a thousand), every face lies
inside its polygons, and the
per-face score counts a face found whole only when one cluster covers it.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from moransac_core.io.datasets import read_label_png

ROOT = Path(__file__).resolve().parents[1]
FACES = ROOT / 'data' / 'lab_faces'
SCRIPT = ROOT / 'scripts' / 'label_lab_faces.py'


def _script() -> object:
    spec = importlib.util.spec_from_file_location('label_lab_faces', SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_committed_labels_are_what_the_script_makes(tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, str(SCRIPT), '--labels', str(tmp_path)],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    faces = json.loads((FACES / 'faces.json').read_text())['frames']
    script = _script()
    for name, frame_faces in faces.items():
        made = read_label_png(tmp_path / f'{name}.png')
        committed = read_label_png(FACES / 'plane_labels' / f'{name}.png')
        # The same up to the pixels a last-bit difference in another CPU's arithmetic can
        # move across a band's edge.
        assert np.mean(made == committed) > 0.999, name
        assert set(np.unique(made)) == {-1, *range(1, len(frame_faces) + 1)}
        for k, face in enumerate(frame_faces, start=1):
            inside = script._mask(face['polygons'], made.shape)  # type: ignore[attr-defined]
            assert not (made == k)[~inside].any(), (name, face['name'])  # within its polygons
            assert (made == k).sum() >= 1000, (name, face['name'])


def test_a_face_counts_found_whole_only_in_one_cluster() -> None:
    score = _script().face_scores  # type: ignore[attr-defined]
    labels = np.full((4, 6), -1)
    labels[:2, :4] = 1  # a face of 8 pixels
    labels[2:, :2] = 2  # another of 4
    pred = np.zeros((4, 6), int)
    pred[:2, :4] = 5
    pred[2:, :2] = 6
    pred[:, 4:] = 5  # the first face's cluster spills onto unlabelled pixels: not counted
    assert score(pred, labels) == [(1.0, 1), (1.0, 1)]
    pred[2:, :2] = 5  # one cluster over both faces: IoU 8 / 12 and 4 / 12
    assert score(pred, labels) == [(8 / 12, 1), (4 / 12, 1)]
    pred[:2, :2] = 7  # the first face split in halves
    (first, pieces), _ = score(pred, labels)
    assert pieces == 2 and first < 0.75
