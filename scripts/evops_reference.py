#!/usr/bin/env python3
"""
Write the EVOPS package's plane-level metrics on random label pairs, the reference that
``test/test_plane_metrics.py`` holds ``moransac_core.evaluation.planes`` to.

evops 1.0.0 pins numpy < 2, so it runs in a throwaway environment, never the project's:

    python3 -m venv /tmp/evops && /tmp/evops/bin/pip install evops==1.0.0
    /tmp/evops/bin/python scripts/evops_reference.py --cases 60 > test/evops_reference.json

The pairs are ground truth with up to 7 planes and unsegmented points (label 0), and a
prediction made from it by relabelling a random share of points, merging two planes and
splitting one: every metric's branch (matches at and under IoU 0.75, part overlaps, lone weak
overlaps) occurs among them.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np
from evops.metrics import fScore, iou, missed, noise, osr, panoptic, precision, recall, usr


def _case(rng: np.random.Generator) -> dict[str, object]:
    n, k = int(rng.integers(12, 120)), int(rng.integers(1, 8))
    gt = rng.integers(0, k + 1, n)
    pred = gt.copy()
    flip = rng.random(n) < rng.uniform(0.0, 0.4)
    pred[flip] = rng.integers(0, k + 3, int(flip.sum()))
    if rng.random() < 0.5:
        pred[pred == 1] = 2  # two planes merged
    if rng.random() < 0.5:
        pred[(pred == 3) & (rng.random(n) < 0.5)] = k + 5  # one split
    a, b = pred.astype(np.int32), gt.astype(np.int32)
    scores = {'precision': precision(a, b, 'iou'), 'recall': recall(a, b, 'iou'),
              'f': fScore(a, b, 'iou'), 'pq': panoptic(a, b, iou, 'iou'),
              'under_seg': usr(a, b, 'iou'), 'over_seg': osr(a, b, 'iou'),
              'missed': missed(a, b, 'iou'), 'noise': noise(a, b, 'iou')}
    return {'pred': pred.tolist(), 'gt': gt.tolist(),
            'evops': {key: float(value) for key, value in scores.items()}}


def main() -> int:
    """Print the cases as one JSON object."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--cases', type=int, default=60)
    parser.add_argument('--seed', type=int, default=1)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    json.dump({'source': 'evops 1.0.0, scripts/evops_reference.py', 'seed': args.seed,
               'cases': [_case(rng) for _ in range(args.cases)]}, sys.stdout)
    sys.stdout.write('\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
