#!/usr/bin/env python3
"""
The learned join's planarity guard against synthetic F and real planarity.

For each ``--sigmas`` value k of ``PairJoinConfig.max_union_sigmas`` (a join needs 90 % of
each component's samples within k sigma of the union's plane): the mean plane-level F and SC
of mo-ransac on a synthetic validation series (never the evaluation seed), and on the nine
lab frames the share of labelled pixels within 10 mm of their cluster's plane (all, and
closer than 1.5 m: the workspace), within the noise model's band (10 mm or 3 sigma(z)), and
the coverage. ``off`` is the pipeline without the learned parts.

    python3 scripts/pair_join_guard_sweep.py --sigmas 3,5,8,12,100
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from moransac_core.evaluation.metrics import evaluate_labels
from moransac_core.evaluation.quality import cluster_quality
from moransac_core.inference.config import MORansacConfig
from moransac_core.inference.frame import segment_frame
from moransac_core.inference.mo_ransac import MORansacSegmenter
from moransac_core.inference.pair_join import PairJoinConfig
from moransac_core.io.datasets import iter_frames
from moransac_core.synthetic import generate_frame

LAB = Path(__file__).resolve().parents[1] / 'moransac_core' / 'data' / 'lab_tabletop'


def lab_planarity(segmenter: MORansacSegmenter) -> dict[str, float]:
    """Mean over the lab frames of bench lab's planarity shares, the near one and coverage."""
    rows = []
    for _, frame in sorted(iter_frames(LAB)):
        result = segment_frame(frame, segmenter)
        quality = cluster_quality(frame, result)
        # Closer than 1.5 m only (the workspace): not one of bench lab's measures.
        _, xyz, labels = result.labelled_points(frame)
        near = (labels > 0) & (xyz[:, 2] < 1.5)
        plane = result.planes[labels[near] - 1]
        points = np.asarray(xyz[near], dtype=np.float64)
        residual = np.abs(np.einsum('ni,ni->n', points, plane[:, :3]) + plane[:, 3])
        rows.append((quality['within_10mm'], (residual < 0.01).mean(),
                     quality['within_noise'], quality['coverage']))
    mean = np.mean(rows, axis=0)
    return dict(zip(('within_10mm', 'within_10mm_near', 'within_noise', 'coverage'),
                    map(float, mean), strict=True))


def synthetic(segmenter: MORansacSegmenter, seed: int, frames: int) -> dict[str, float]:
    """Mean plane-level F and SC over a synthetic series."""
    scores = []
    for index in range(frames):
        frame = generate_frame(seed, index)
        result = segment_frame(frame, segmenter)
        scores.append(evaluate_labels(result.labels, frame.labels, frame.depth_m, frame.K))
    return {key: float(np.mean([s[key] for s in scores])) for key in ('f', 'sc')}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or '').split('\n\n')[0])
    parser.add_argument('--sigmas', default='3,5,8,12,100')
    parser.add_argument('--seed', type=int, default=900, help='validation series')
    parser.add_argument('--frames', type=int, default=20)
    args = parser.parse_args(argv)
    settings: list[tuple[str, PairJoinConfig]] = [('off', PairJoinConfig(enabled=False))]
    settings += [(k, PairJoinConfig(max_union_sigmas=float(k))) for k in args.sigmas.split(',')]
    print('| guard k | synthetic F | synthetic SC | lab within 10 mm | lab within 10 mm, '
          'z < 1.5 m | lab within noise band | lab coverage |')
    print('|---|---:|---:|---:|---:|---:|---:|')
    for label, join in settings:
        segmenter = MORansacSegmenter(MORansacConfig(pair_join=join))
        synth = synthetic(segmenter, args.seed, args.frames)
        lab = lab_planarity(segmenter)
        print(f'| {label} | {synth["f"]:.3f} | {synth["sc"]:.3f} | {lab["within_10mm"]:.3f} | '
              f'{lab["within_10mm_near"]:.3f} | {lab["within_noise"]:.3f} | '
              f'{lab["coverage"]:.3f} |', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
