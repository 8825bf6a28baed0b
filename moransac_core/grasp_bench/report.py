"""
The benchmark's tables in the paper's format, its JSON, and a bar chart.

* :func:`table_ii`: rows = method and strategy; Plane S, C, Curved S, C, Overall S, C, each
  cell ``0.717 (38 / 53)`` (rate, then count over denominator).
* :func:`table_iii`: MO-RANSAC against SuctionNet-1Billion's normal-STD baseline: Success and
  Clearance.
* :func:`reasons_table`: how each row's attempts ended.
* :func:`plot_rates`: overall success and clearance per row as a PNG.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from moransac_core.grasp_bench.protocol import (
    GROUPS,
    Attempt,
    BenchReport,
    ProtocolConfig,
    RoundOutcome,
    RowResult,
)

__all__ = [
    'TABLE_III_METHODS', 'cell', 'markdown', 'plot_rates', 'reasons_table', 'report_from_json',
    'table_ii', 'table_iii', 'write_json',
]

TABLE_III_METHODS = ('suctionnet-normal-std', 'mo-ransac')
"""The rows of the Table III analogue, in the paper's order."""


def cell(numerator: int, denominator: int) -> str:
    """``'0.717 (38 / 53)'``; ``'- (0 / 0)'`` when the denominator is 0."""
    if denominator == 0:
        return f'- ({numerator} / 0)'
    return f'{numerator / denominator:.3f} ({numerator} / {denominator})'


def _rates(row: RowResult, group: str) -> tuple[str, str]:
    counts = row.counts()[group]
    return (cell(counts['successes'], counts['attempts']),
            cell(counts['cleared'], counts['objects']))


def table_ii(report: BenchReport) -> str:
    """Format the Table II analogue: every row, split Plane / Curved / Overall."""
    lines = ['| Method | Strategy | Plane S | Plane C | Curved S | Curved C | Overall S '
             '| Overall C |', '|---|---|---|---|---|---|---|---|']
    for row in report.rows:
        cells = [c for g in (*GROUPS, 'overall') for c in _rates(row, g)]
        lines.append(f'| {row.method} | {row.strategy or "-"} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def table_iii(report: BenchReport) -> str:
    """Format the Table III analogue: normal-STD baseline and MO-RANSAC rows; '' if neither ran."""
    rows = [r for m in TABLE_III_METHODS for r in report.rows if r.method == m]
    if not rows:
        return ''
    lines = ['| Method | Success | Clearance |', '|---|---|---|']
    for row in rows:
        success, clearance = _rates(row, 'overall')
        name = row.name if row.method != 'suctionnet-normal-std' else (
            'SuctionNet-1Billion normal-STD baseline')
        lines.append(f'| {name} | {success} | {clearance} |')
    return '\n'.join(lines)


def reasons_table(report: BenchReport) -> str:
    """Per row, how often each attempt outcome occurred, most frequent first."""
    lines = ['| Row | Attempts | Outcomes |', '|---|---|---|']
    for row in report.rows:
        reasons = row.reasons()
        total = sum(reasons.values())
        text = ', '.join(f'{k} {v}' for k, v in reasons.items())
        lines.append(f'| {row.name} | {total} | {text} |')
    return '\n'.join(lines)


def markdown(report: BenchReport) -> str:
    """Every table with a heading line giving the settings (and the mix, unless standard)."""
    s = report.settings()
    cup = s['cup']
    mix = report.config.scene.mix
    header = (f'Simulated grasp benchmark: {s["rounds"]} rounds, seed {s["seed"]}, '
              + ('' if mix == 'standard' else f'{mix} scene mix, ') +
              f'{s["boxes"]} boxes + {s["cylinders"]} cans a round, cup radius '
              f'{cup["radius_m"] * 1e3:g} mm, compliance {cup["compliance_m"] * 1e3:g} mm, '
              f'max angle {cup["max_angle_deg"]:g} deg, '
              f'{s["image"][0]}x{s["image"][1]} images, sensor noise '
              f'{"on" if s["sensor_noise"] else "off"}. S: success (sealed / attempts), '
              'C: clearance (cleared / objects); attempts on no object count in Overall only.')
    parts = [header, table_ii(report)]
    third = table_iii(report)
    if third:
        parts.append(third)
    parts.append(reasons_table(report))
    return '\n\n'.join(parts)


def write_json(report: BenchReport, path: Path) -> Path:
    """Write :meth:`BenchReport.to_json` and the scene mix to ``path`` (folders created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = report.to_json()
    data['settings']['mix'] = report.config.scene.mix
    path.write_text(json.dumps(data, indent=1))
    return path


def report_from_json(data: dict[str, Any]) -> BenchReport:
    """
    Rebuild a report from :func:`write_json`'s data, for the tables and the plot.

    The settings come back as far as the JSON holds them (rounds, seed, object counts, the
    scene mix, ``'standard'`` in files written before it was recorded, the cup, the image
    size, the removal rules; not the intrinsics); the rows and every attempt come back whole.
    """
    from moransac_core.grasp_bench.cup import CupConfig
    from moransac_core.grasp_bench.scenes import BenchSceneConfig
    from moransac_core.synthetic import SyntheticConfig

    settings = data['settings']
    width, height = settings['image']
    synthetic = SyntheticConfig(kind='mixed', wall_probability=0.0, image_width_px=width,
                                image_height_px=height, cx_px=width / 2, cy_px=height / 2,
                                sensor_noise=settings['sensor_noise'])
    config = ProtocolConfig(
        rounds=settings['rounds'], seed=settings['seed'],
        scene=BenchSceneConfig(n_boxes=settings['boxes'], n_cylinders=settings['cylinders'],
                               mix=settings.get('mix', 'standard')),
        synthetic=synthetic, cup=CupConfig(**settings['cup']),
        failures_before_hand_removal=settings['failures_before_hand_removal'],
        empty_picks_before_hand_removal=settings['empty_picks_before_hand_removal'])
    rows = []
    for row in data['rows']:
        rounds = []
        for r in row['rounds']:
            attempts = [Attempt(**{**a, 'removed_by_hand': tuple(a['removed_by_hand']),
                                   'angle_deg': _nan(a['angle_deg']),
                                   'deviation_m': _nan(a['deviation_m'])})
                        for a in r['attempts']]
            rounds.append(RoundOutcome(r['round'], {int(k): v for k, v in r['objects'].items()},
                                       list(r['cleared']), list(r['by_hand']), attempts,
                                       bool(r['capped'])))
        rows.append(RowResult(row['method'], row['strategy'], rounds))
    return BenchReport(config, rows, float(data.get('seconds', 0.0)),
                       float(data.get('render_seconds', 0.0)))


def _nan(value: float | None) -> float:
    return float('nan') if value is None else float(value)


def plot_rates(report: BenchReport, path: Path) -> Path:
    """Bar chart of overall success and clearance per row; returns the PNG's path."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    names = [row.name for row in report.rows]
    success, clearance = [], []
    for row in report.rows:
        counts = row.counts()['overall']
        success.append(counts['successes'] / counts['attempts'] if counts['attempts'] else 0.0)
        clearance.append(counts['cleared'] / counts['objects'] if counts['objects'] else 0.0)
    width = 0.38
    x = list(range(len(names)))
    fig, ax = plt.subplots(figsize=(max(6.0, 0.75 * len(names) + 2), 4.2), dpi=120)
    bars_s = ax.bar([i - width / 2 for i in x], success, width, label='success')
    bars_c = ax.bar([i + width / 2 for i in x], clearance, width, label='clearance')
    for bars in (bars_s, bars_c):
        ax.bar_label(bars, fmt='%.2f', fontsize=7, padding=1)
    ax.set_xticks(x)
    ax.set_xticklabels(names, rotation=35, ha='right', fontsize=8)
    ax.set_ylim(0.0, 1.08)
    ax.set_ylabel('rate')
    s = report.settings()
    ax.set_title(f'Simulated suction grasping, {s["rounds"]} rounds of {s["boxes"]} boxes + '
                 f'{s["cylinders"]} cans', fontsize=10)
    ax.legend(loc='upper left', bbox_to_anchor=(1.0, 1.0), frameon=False)
    ax.grid(axis='y', alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
