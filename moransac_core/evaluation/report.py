"""Scoring segmenters against ground-truth plane labels over a series of frames."""

from __future__ import annotations

import sys
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from moransac_core.errors import FrameError
from moransac_core.evaluation.metrics import evaluate_labels
from moransac_core.evaluation.planes import PLANE_METRICS
from moransac_core.inference.frame import PipelineConfig, prepare_cloud, segment_frame
from moransac_core.inference.segmenter import PlaneSegmenter
from moransac_core.io.frames import Frame

__all__ = [
    'METRICS',
    'OBJECT_METRIC',
    'OBJECT_METRIC_NOTE',
    'PLANE_METRICS',
    'EvalReport',
    'evaluate_methods',
    'include_report',
    'markdown_table',
    'plot_voxel_sweep',
    'report_from_json',
]

METRICS = ('voi', 'ri', 'sc')
OBJECT_METRIC = 'object_purity_err'
"""Per-frame key of :func:`~moransac_core.evaluation.metrics.object_purity_error`, present only for
frames that carry object ids (and absent from reports written before it existed)."""
OBJECT_METRIC_NOTE = (
    "obj purity err: share of clustered voxels whose cluster's majority object is another one "
    '(the table counts as an object; - = no object ids in the frames, or an older report).'
)


@dataclass
class EvalReport:
    """
    Per-frame scores of every method.

    ``scores[method][voxel]`` is a list of ``{'voi', 'ri', 'sc'}`` per frame, plus
    ``'object_purity_err'`` for frames with object ids, and ``seconds[method]`` the
    segmentation wall time per frame.
    """

    methods: list[str]
    voxels_m: list[float]
    frames: list[str] = field(default_factory=list)
    scores: dict[str, dict[float, list[dict[str, float]]]] = field(default_factory=dict)
    seconds: dict[str, list[float]] = field(default_factory=dict)
    errors: list[str] = field(default_factory=list)

    def summary(self, method: str, voxel_m: float,
                frames: set[str] | None = None) -> dict[str, float]:
        """
        Mean VOI, RI, SC, plane-level metrics, object purity error, median ms/frame.

        Those of ``method`` at ``voxel_m``, over all frames or the named ``frames``. The
        object purity error and the plane-level metrics are means over the frames that have
        them (reports written before they existed have none); NaN when none has.
        """
        rows = [row for name, row in zip(self.frames, self.scores[method][voxel_m],
                                         strict=True) if frames is None or name in frames]
        out = {key: float(np.mean([row[key] for row in rows])) if rows else float('nan')
               for key in METRICS}
        for key in (*PLANE_METRICS, OBJECT_METRIC):
            values = [float(row[key]) for row in rows if row.get(key) is not None]
            out[key] = float(np.mean(values)) if values else float('nan')
        times = self.seconds[method]
        out['ms_per_frame'] = float(np.median(times) * 1e3) if times else float('nan')
        return out

    def to_json(self) -> dict[str, Any]:
        """Return a JSON-serialisable view: summaries per voxel and all per-frame numbers."""
        return {
            'frames': self.frames,
            'errors': self.errors,
            'voxels_m': self.voxels_m,
            'summary': {str(v): {m: _json_summary(self.summary(m, v)) for m in self.methods}
                        for v in self.voxels_m},
            'per_frame': {m: {'seconds': self.seconds[m],
                              **{str(v): self.scores[m][v] for v in self.voxels_m}}
                          for m in self.methods},
        }


def _json_summary(summary: dict[str, float]) -> dict[str, float | None]:
    """``summary`` with a missing mean (NaN) as null (JSON has no NaN)."""
    return {key: None if np.isnan(value) else value for key, value in summary.items()}


def evaluate_methods(
    frames: Iterable[tuple[str, Frame | FrameError]],
    segmenters: dict[str, PlaneSegmenter],
    voxels_m: list[float],
    pipeline: PipelineConfig | None = None,
    total: int | None = None,
    progress: bool = True,
) -> EvalReport:
    """
    Run every segmenter on every frame and score it at every voxel size.

    A frame that failed to load or has no ``labels`` is recorded in ``errors``, reported on
    stderr, and skipped. Frames with ``objects`` are also scored for object purity.
    """
    from tqdm import tqdm

    pipeline = pipeline or PipelineConfig()
    report = EvalReport(list(segmenters), list(voxels_m))
    for name in segmenters:
        report.scores[name] = {v: [] for v in voxels_m}
        report.seconds[name] = []
    bar = tqdm(total=None if total is None else total * len(segmenters), disable=not progress,
               unit='run', desc='eval', file=sys.stderr)
    for frame_name, frame in frames:
        if isinstance(frame, FrameError):
            _report_error(report, str(frame))
            bar.update(len(segmenters))
            continue
        if frame.labels is None:
            _report_error(report, f'{frame_name}: no ground-truth labels, skipped')
            bar.update(len(segmenters))
            continue
        report.frames.append(frame_name)
        prepared = prepare_cloud(frame, pipeline)  # one cloud for all methods, timed in each
        for name, segmenter in segmenters.items():
            bar.set_postfix_str(name)
            result = segment_frame(frame, segmenter, pipeline, prepared)
            report.seconds[name].append(result.seconds)
            for voxel in voxels_m:
                report.scores[name][voxel].append(
                    evaluate_labels(result.labels, frame.labels, frame.depth_m, frame.K, voxel,
                                    frame.objects))
            bar.update(1)
    bar.close()
    return report


def _report_error(report: EvalReport, message: str) -> None:
    report.errors.append(message)
    print(message, file=sys.stderr)


def report_from_json(data: dict[str, Any]) -> EvalReport:
    """
    Rebuild an :class:`EvalReport` from :meth:`EvalReport.to_json` output.

    Reports written before the object purity error existed load as frames without it.
    """
    try:
        voxels = [float(v) for v in data['voxels_m']]
        per_frame = data['per_frame']
        report = EvalReport(list(per_frame), voxels, list(data['frames']),
                            errors=list(data.get('errors', [])))
        for method, rows in per_frame.items():
            report.seconds[method] = [float(t) for t in rows['seconds']]
            report.scores[method] = {v: list(rows[str(v)]) for v in voxels}
    except (KeyError, TypeError, ValueError) as error:
        raise ValueError(f'not an eval report (moransac eval --json): {error!r}') from error
    return report


def include_report(report: EvalReport, other: EvalReport, source: str) -> None:
    """
    Add the methods of ``other`` (same frames, every voxel of ``report``) to ``report``.

    Methods ``report`` already has keep their own numbers. Raises ValueError naming
    ``source`` when the frames differ or a voxel size is missing.
    """
    if other.frames != report.frames:
        raise ValueError(f'{source}: scored other frames ({len(other.frames)}) than this run '
                         f'({len(report.frames)})')
    missing = [v for v in report.voxels_m if v not in other.voxels_m]
    if missing:
        raise ValueError(f'{source}: has no scores at voxel size(s) {missing}')
    for method in other.methods:
        if method in report.methods:
            continue
        report.methods.append(method)
        report.scores[method] = {v: other.scores[method][v] for v in report.voxels_m}
        report.seconds[method] = other.seconds[method]


def markdown_table(report: EvalReport, voxel_m: float, frames: set[str] | None = None,
                   which: str = '') -> str:
    """
    Return the summary at ``voxel_m`` as markdown tables (best of each metric in bold).

    The scene-level table (VOI, RI, SC, the object purity error, ms/frame; ``obj purity err``
    explained in a line under it, ``-`` where no frame has object ids), then the plane-level
    one (EVOPS's definitions at IoU 0.75; left out for reports written before it), over all
    frames or the named ``frames`` (``which`` says which in the heading, e.g. ``'dense'``).
    """
    summaries = {m: report.summary(m, voxel_m, frames) for m in report.methods}
    count = len(report.frames) if frames is None else len(frames & set(report.frames))
    lower = {'voi', OBJECT_METRIC, 'under_seg', 'over_seg', 'missed', 'noise'}
    best = {}
    for key in (*METRICS, OBJECT_METRIC, *PLANE_METRICS):
        values = [s[key] for s in summaries.values() if not np.isnan(s[key])]
        best[key] = (min(values) if key in lower else max(values)) if values else float('nan')
    lines = [
        f'Voxel {voxel_m * 1000:g} mm, {count}{" " + which if which else ""} frames',
        '',
        '| method | VOI ↓ | RI ↑ | SC ↑ | obj purity err ↓ | ms/frame |',
        '|---|---:|---:|---:|---:|---:|',
    ]
    for method, s in summaries.items():
        cells = [_cell(s[k], best[k]) for k in (*METRICS, OBJECT_METRIC)]
        lines.append(f'| {method} | ' + ' | '.join(cells) + f' | {s["ms_per_frame"]:.0f} |')
    lines += ['', OBJECT_METRIC_NOTE]
    if any(not np.isnan(s['f']) for s in summaries.values()):
        lines += ['', 'Plane level (EVOPS: a face found at IoU >= 0.75; means over frames)', '',
                  '| method | precision ↑ | recall ↑ | F ↑ | PQ ↑ | under-seg ↓ | over-seg ↓ '
                  '| missed ↓ | noise ↓ |',
                  '|---|---:|---:|---:|---:|---:|---:|---:|---:|']
        for method, s in summaries.items():
            cells = [_cell(s[k], best[k]) for k in PLANE_METRICS]
            lines.append(f'| {method} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def _cell(value: float, best: float) -> str:
    """``value`` to 3 decimals, bold when it equals ``best``; ``-`` for NaN."""
    if np.isnan(value):
        return '-'
    return f'**{value:.3f}**' if np.isclose(value, best) else f'{value:.3f}'


def plot_voxel_sweep(report: EvalReport, path: Path) -> Path:
    """Plot RI and SC against voxel size for every method (the paper's Fig. 3) as a PNG."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    voxels_mm = [v * 1000 for v in report.voxels_m]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for ax, metric, title in zip(axes, METRICS[::-1], ('SC ↑', 'RI ↑', 'VOI ↓'), strict=True):
        for method in report.methods:
            values = [report.summary(method, v)[metric] for v in report.voxels_m]
            ax.plot(voxels_mm, values, marker='o', label=method)
        ax.set_xscale('log')
        ax.minorticks_off()
        ax.set_xticks(voxels_mm, [f'{v:g}' for v in voxels_mm])
        ax.set_xlabel('voxel size (mm)')
        ax.set_title(title)
        ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc='lower center', ncol=min(len(labels), 8), fontsize=8)
    fig.suptitle(f'{len(report.frames)} frames')
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
