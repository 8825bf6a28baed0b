#!/usr/bin/env python3
"""
The merge's boundary rules switched on one at a time, on synthetic frames.

    python scripts/boundary_ablation.py --seed 900 --frames 10   # validation series

Prints the eval table (5 mm voxels) of fps-postprocess and mo-ransac in each setting
(docs/BENCHMARKS.md, "Boundary evidence in the merge"): none; the first free-space test
(3 closest pairs, 2 pixels each, 10 mm, no split); then free space along the boundary
(16 lines, thin holes, noise-scaled tau) with the seam split, adjacency, step and
the faint-seam colour edge added in turn (the last is the default); and the opt-in median
colour test on top. Use validation seeds (900-999) for choices; seed 1 is the evaluation
series.
"""

from __future__ import annotations

import argparse

from moransac_core.evaluation.report import evaluate_methods, markdown_table
from moransac_core.inference import MORansacConfig, MORansacSegmenter
from moransac_core.inference.boundaries import BoundaryConfig
from moransac_core.synthetic import generate_frame

_FIRST = {'free_space_pairs': 3, 'free_space_fraction': 1.0, 'free_space_min_pixels': 2,
          'free_space_tau_m': 0.01, 'seam_split': False, 'adjacency': False, 'step': False,
          'colour_seam': False, 'colour_seam_fraction': 0.1}
SETTINGS = {
    'none': BoundaryConfig(**{**_FIRST, 'free_space': False}),
    'free-first': BoundaryConfig(**_FIRST),
    'seam lines + split': BoundaryConfig(seam_split=True, adjacency=False, step=False,
                                         colour_seam=False),
    '+adjacency': BoundaryConfig(step=False, colour_seam=False),
    '+step': BoundaryConfig(colour_seam=False),
    '+colour-seam (default)': BoundaryConfig(),
    '+median-colour': BoundaryConfig(colour=True),
}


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
