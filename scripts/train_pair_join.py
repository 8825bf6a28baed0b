#!/usr/bin/env python3
"""
Train the learned merge decision (the pair classifier of ``moransac_core/inference/pair_join``)
and measure its designs on the evaluation seed.

The recipe, on two CPU cores (the pairs in 2 minutes, the trees in seconds, the validation
and the scoring about 8 minutes a design):

1. Frames of synthetic series ``--train-seed`` (never the evaluation seed 1, nor the
   validation seeds 900-909) run through the shipped pipeline up to the merge
   (``MORansacSegmenter.merge_groups(record=True)``: the inference's own cloud, normals, N,
   sampling and seeds, the learned parts off). Two kinds of pairs are samples: every merge
   Algorithm 2 and the boundary rules allow (the question the learned *part* answers), and
   every two touching groups after the merge (the question of the *join*), each with the
   features the inference computes (``PairFeatures``) and the exact label: one ground-truth
   planar face (both groups' majority) or two. Pairs where either group's majority holds
   under half of its points are left out.
2. scikit-learn's ``HistGradientBoostingClassifier`` (seeded) learns them; the trees are
   copied into plain arrays (``PairModel``) and saved to ``--out``.
3. The two thresholds (join at, part below) are those of the best mean F on the validation
   series ``--val-seed``, never on the evaluation seed.
4. Every design is scored on ``--eval-seed`` (all frames and the dense ones, the even
   indices) with EVOPS's plane-level metrics and SC/VOI at 5 mm voxels, beside the same
   pipeline without the learned parts.

Designs (``--designs``):

``gbm``        mo-ransac's groups (seam split on), gradient-boosted trees (the shipped one).
``logistic``   the same pairs, logistic regression on the standardised features.
``gbm-norules`` the boundary rules' veto off: the trees, trained on that regime's own pairs,
               alone part what Algorithm 2 allows (the seam split still runs).
``gbm-noseam`` the seam split off, trees trained on that regime's own pairs.
``fps-gbm``    fps-postprocess's groups (no network) with the ``gbm`` trees: what the learned
               merge adds without the network.

Usage::

    python3 scripts/train_pair_join.py --out moransac_core/weights/pair_join.npz \\
        --json docs/pair_join_designs.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any, cast

import numpy as np

from moransac_core.evaluation.metrics import evaluate_labels
from moransac_core.inference.config import MORansacConfig
from moransac_core.inference.frame import PipelineConfig, prepare_cloud, segment_frame
from moransac_core.inference.mo_ransac import MORansacSegmenter
from moransac_core.inference.pair_join import (
    FEATURES,
    PairJoinConfig,
    PairModel,
    pair_candidates,
)
from moransac_core.synthetic import generate_frame

SCORES = ('f', 'precision', 'recall', 'pq', 'under_seg', 'over_seg', 'missed', 'sc', 'voi')
JOIN_THRESHOLDS = (0.5, 0.7)
PART_THRESHOLDS = (0.0, 0.1, 0.2, 0.3)


def _config(design: str, join: PairJoinConfig | None = None) -> MORansacConfig:
    join = join if join is not None else PairJoinConfig(enabled=False)
    if design == 'gbm-norules':
        join = dataclasses.replace(join, rules=False)
    config = MORansacConfig(variant='fps-postprocess' if design.startswith('fps') else 'rgbd',
                            pair_join=join)
    if design == 'gbm-noseam':
        config = dataclasses.replace(
            config, boundary=dataclasses.replace(config.boundary, seam_split=False))
    return config


def _face_table(frame: Any, pixel_index: np.ndarray, labels: np.ndarray,
                count: int) -> np.ndarray:
    """(count, faces) ground-truth face counts of the points of every label."""
    gt = np.asarray(frame.labels).reshape(-1)[pixel_index].astype(np.int64)
    keep = (labels >= 0) & (gt >= 0)
    table = np.zeros((count, int(gt.max(initial=0)) + 1), np.int64)
    np.add.at(table, (labels[keep], gt[keep]), 1)
    return table


def _target(table_a: np.ndarray, table_b: np.ndarray) -> int:
    """1: both groups mostly one planar face; 0: two faces; -1: either under half pure."""
    if min(table_a.sum(), table_b.sum()) == 0:
        return -1
    if table_a.max() < 0.5 * table_a.sum() or table_b.max() < 0.5 * table_b.sum():
        return -1
    major = int(table_a.argmax())
    return int(major == int(table_b.argmax()) and major > 0)


def collect(design: str, seed: int, frames: int, cache: Path,
            pipeline: PipelineConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Training pairs of a synthetic series: features (M, F), targets (M,), source (M,).

    Source 0: a merge Algorithm 2 and the rules allowed (the learned part's question);
    1: two touching groups after the merge (the join's). Cached per frame in ``cache``.
    """
    from tqdm import tqdm

    segmenter: MORansacSegmenter | None = None
    xs, ys, sources = [], [], []
    for index in tqdm(range(frames), desc=f'{design} seed {seed}', file=sys.stderr):
        path = cache / f'{design}-{seed}-{index}.npz'
        if not path.is_file():
            if segmenter is None:
                segmenter = MORansacSegmenter(_config(design))
            frame = generate_frame(seed, index)
            cloud = prepare_cloud(frame, pipeline).cloud
            merged = segmenter.merge_groups(cloud, record=True)
            features = merged.features
            assert features is not None
            table = _face_table(frame, cloud.pixel_index, features.labels, features.count)
            rows, targets, source = [], [], []
            for a, b in merged.queries:
                rows.append(features.features(a, b))
                targets.append(_target(table[a].sum(axis=0), table[b].sum(axis=0)))
                source.append(0)
            candidates = pair_candidates(features, merged.cluster_group, merged.count)
            group_table = np.zeros((merged.count, table.shape[1]), np.int64)
            np.add.at(group_table, merged.cluster_group, table)
            for (a, b), row in zip(candidates.pairs, candidates.features, strict=True):
                rows.append(row)
                targets.append(_target(group_table[a], group_table[b]))
                source.append(1)
            np.savez(path, x=np.array(rows).reshape(-1, len(FEATURES)), y=np.array(targets),
                     source=np.array(source))
        with np.load(path) as data:
            xs.append(data['x'])
            ys.append(data['y'])
            sources.append(data['source'])
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(sources)


class _Logistic:
    """Standardised logistic regression with the PairModel's ``probability``."""

    def __init__(self, x: np.ndarray, y: np.ndarray) -> None:
        from sklearn.linear_model import LogisticRegression

        self.fill = np.nanmedian(x, axis=0)
        x = self._fill(x)
        self.mean, self.scale = x.mean(axis=0), x.std(axis=0) + 1e-9
        self.model = LogisticRegression(max_iter=5000, C=1.0).fit(
            (x - self.mean) / self.scale, y)

    def _fill(self, x: np.ndarray) -> np.ndarray:
        return np.where(np.isnan(x), self.fill, x)

    def probability(self, x: np.ndarray) -> np.ndarray:
        z = (self._fill(x) - self.mean) / self.scale
        return cast('np.ndarray', self.model.predict_proba(z)[:, 1])


def train_gbm(x: np.ndarray, y: np.ndarray, recipe: str) -> PairModel:
    """Gradient-boosted trees on the pairs, copied into a PairModel."""
    from sklearn.ensemble import HistGradientBoostingClassifier

    classifier = HistGradientBoostingClassifier(
        max_iter=300, learning_rate=0.08, max_leaf_nodes=15, min_samples_leaf=20,
        l2_regularization=1.0, early_stopping=False, random_state=0)
    classifier.fit(x, y)
    model = PairModel.from_sklearn(classifier, recipe)
    agree = np.abs(model.probability(x) - classifier.predict_proba(x)[:, 1]).max()
    if agree > 1e-9:
        raise RuntimeError(f'the exported trees differ from scikit-learn by {agree:g}')
    return model


def run_series(config: MORansacConfig, seed: int, frames: int, pipeline: PipelineConfig,
               model: Any = None) -> list[dict[str, float]]:
    """Segment and score a synthetic series with ``config`` (``model``: the pair model)."""
    import moransac_core.inference.mo_ransac as mo_ransac

    rows = []
    original = mo_ransac.load_pair_model
    if model is not None:  # a model in memory (the logistic design) instead of a file
        mo_ransac.load_pair_model = lambda path: model
    try:
        segmenter = MORansacSegmenter(config)
        for index in range(frames):
            frame = generate_frame(seed, index)
            result = segment_frame(frame, segmenter, pipeline)
            rows.append(evaluate_labels(result.labels, frame.labels, frame.depth_m, frame.K,
                                        0.005, frame.objects))
    finally:
        mo_ransac.load_pair_model = original
    return rows


def mean_scores(rows: list[dict[str, float]]) -> dict[str, float]:
    """Mean of every score over frames."""
    return {key: float(np.mean([row[key] for row in rows])) for key in SCORES}


def _row(design: str, label: str, subset: str, scores: dict[str, float]) -> str:
    return (f'| {design} | {label} | {subset} | '
            + ' | '.join(f'{scores[k]:.3f}' for k in SCORES) + ' |')


def _train(design: str, args: argparse.Namespace, pipeline: PipelineConfig) -> Any:
    x, y, source = collect('gbm' if design == 'logistic' else design, args.train_seed,
                           args.train_frames, args.cache, pipeline)
    keep = y >= 0
    x, y, source = x[keep], y[keep], source[keep]
    print(f'{design}: {len(y)} pairs ({int((source == 0).sum())} merge questions, '
          f'{int((source == 1).sum())} touching after the merge), {int(y.sum())} one face',
          file=sys.stderr)
    start = time.perf_counter()
    if design == 'logistic':
        model: Any = _Logistic(x, y)
    else:
        model = train_gbm(x, y, f'python3 scripts/train_pair_join.py --train-seed '
                          f'{args.train_seed} --train-frames {args.train_frames} '
                          f'(design {design}, {len(y)} pairs)')
    print(f'{design}: trained in {time.perf_counter() - start:.1f} s', file=sys.stderr)
    return model


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or '').split('\n\n')[0])
    parser.add_argument('--train-seed', type=int, default=2000)
    parser.add_argument('--train-frames', type=int, default=80)
    parser.add_argument('--val-seed', type=int, default=900)
    parser.add_argument('--val-frames', type=int, default=20)
    parser.add_argument('--eval-seed', type=int, default=1)
    parser.add_argument('--eval-frames', type=int, default=50)
    parser.add_argument('--designs', default='gbm,gbm-norules,logistic,fps-gbm')
    parser.add_argument('--cache', type=Path, default=Path('/tmp/pair_join_cache'))
    parser.add_argument('--out', type=Path, default=None,
                        help="write the gbm design's model here (.npz)")
    parser.add_argument('--json', type=Path, default=None)
    args = parser.parse_args(argv)
    args.cache.mkdir(parents=True, exist_ok=True)
    pipeline = PipelineConfig()
    results: dict[str, Any] = {'features': list(FEATURES), 'designs': {}}
    models: dict[str, Any] = {}
    for design in args.designs.split(','):
        if design == 'fps-gbm':
            if 'gbm' not in models:
                raise SystemExit('fps-gbm needs the gbm design first in --designs')
            model = models['gbm']
        else:
            model = _train(design, args, pipeline)
        models[design] = model
        in_memory = None if isinstance(model, PairModel) else model
        model_path = args.cache / f'model-{design}.npz'
        if isinstance(model, PairModel):
            model.save(model_path)

        def config(join: float, part: float, design: str = design,
                   model_path: Path = model_path) -> MORansacConfig:
            return _config(design, PairJoinConfig(
                enabled=True, model_path=model_path, join_probability=join,
                part_probability=part))

        validation = {}
        for join in JOIN_THRESHOLDS:
            for part in PART_THRESHOLDS:
                scores = mean_scores(run_series(config(join, part), args.val_seed,
                                                args.val_frames, pipeline, in_memory))
                validation[(join, part)] = scores
                print(f'{design}: validation join {join} part {part}: F {scores["f"]:.3f} '
                      f'SC {scores["sc"]:.3f}', file=sys.stderr)
        join, part = max(validation, key=lambda key: (validation[key]['f'], -key[1], -key[0]))
        entry: dict[str, Any] = {
            'join_probability': join, 'part_probability': part,
            'validation': {f'join {j} part {p}': s for (j, p), s in validation.items()}}
        plain = _config('gbm' if design == 'gbm-norules' else design)
        settings = [('without learned parts', plain), ('join only', config(join, 0.0))]
        if part > 0:
            settings.append(('join and part', config(join, part)))
        for label, setting in settings:
            rows = run_series(setting, args.eval_seed, args.eval_frames, pipeline, in_memory)
            dense = [row for i, row in enumerate(rows) if i % 2 == 0]
            entry[label] = {'all': mean_scores(rows), 'dense': mean_scores(dense)}
            print(_row(design, label, 'all', entry[label]['all']))
            print(_row(design, label, 'dense', entry[label]['dense']), flush=True)
        results['designs'][design] = entry
        if args.json is not None:  # after every design: a later failure keeps the earlier
            args.json.write_text(json.dumps(results, indent=1) + '\n')
        if design == 'gbm' and args.out is not None:
            assert isinstance(model, PairModel)
            recipe = model.recipe + f'; validation seed {args.val_seed}: join {join}, part {part}'
            dataclasses.replace(model, recipe=recipe).save(args.out)
            print(f'wrote {args.out} (join {join}, part {part})', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
