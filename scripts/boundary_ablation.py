#!/usr/bin/env python3
"""
The merge's boundary tests switched off, free space only, and both, on synthetic frames.

    python scripts/boundary_ablation.py --seed 900 --frames 10   # validation series

Prints the eval table (5 mm voxels) of fps-postprocess and mo-ransac in each setting
(docs/BENCHMARKS.md, "Boundary evidence in the merge"). Use validation seeds (900-999) for
choices; seed 1 is the evaluation series.
"""

from __future__ import annotations

import argparse

from moransac_core.boundaries import BoundaryConfig
from moransac_core.evaluation import evaluate_methods, markdown_table
from moransac_core.inference import MORansacConfig, MORansacSegmenter
from moransac_core.synthetic import generate_frame

SETTINGS = {'none': BoundaryConfig(free_space=False, colour=False),
            'free': BoundaryConfig(), 'colour': BoundaryConfig(colour=True),
            'edge': BoundaryConfig(edge=True)}


def main() -> None:
    """Run the ablation and print its table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--seed', type=int, default=900)
    parser.add_argument('--frames', type=int, default=10)
    args = parser.parse_args()
    segmenters = {f'{name}-{setting}': MORansacSegmenter(MORansacConfig(variant=variant,
                                                                        boundary=boundary))
                  for variant, name in (('fps-postprocess', 'fps'), ('rgbd', 'mo'))
                  for setting, boundary in SETTINGS.items()}
    frames = ((f'{args.seed}#{i}', generate_frame(args.seed, i)) for i in range(args.frames))
    report = evaluate_methods(frames, segmenters, [0.005], total=args.frames)
    print(markdown_table(report, 0.005))


if __name__ == '__main__':
    main()
