"""
The simulated suction grasp benchmark (the paper's Tables II and III), ``moransac grasp-bench``.

Each round renders a seeded synthetic scene (``scenes``) from a wrist-camera observe pose,
asks a picker (``pickers``: a segmentation method plus a target strategy, perfect segments,
or SuctionNet-1Billion's normal-STD baseline in ``normal_std``) for a suction point, judges
the seal from ground truth with one cup model for every method (``cup``), lifts a sealed
object away while what rested on it settles (``settle``), and removes by hand what failed
twice (``protocol``). ``report`` prints the paper's tables and writes JSON and a plot;
``command`` is the sub-command.

* :mod:`~moransac_core.grasp_bench.scenes`: :func:`round_scene`, :class:`BenchSceneConfig`.
* :mod:`~moransac_core.grasp_bench.settle`: :func:`remove_and_settle`.
* :mod:`~moransac_core.grasp_bench.cup`: :class:`SealJudge`, :class:`CupConfig`,
  :class:`SealVerdict`.
* :mod:`~moransac_core.grasp_bench.normal_std`: :func:`pick_normal_std`.
* :mod:`~moransac_core.grasp_bench.pickers`: :class:`LabelPicker`, :class:`NormalStdPicker`.
* :mod:`~moransac_core.grasp_bench.protocol`: :func:`run_round`, :func:`run_benchmark`,
  :class:`ProtocolConfig`.
* :mod:`~moransac_core.grasp_bench.report`: :func:`table_ii`, :func:`table_iii`,
  :func:`plot_rates`.

Open3D, SciPy and Matplotlib are imported only where they are used.
"""

from moransac_core.grasp_bench.cup import CupConfig, SealJudge, SealVerdict, judge_seal
from moransac_core.grasp_bench.normal_std import NormalStdConfig, pick_normal_std
from moransac_core.grasp_bench.pickers import (
    LabelPicker,
    NormalStdPicker,
    Pick,
    PickResult,
    centroid_rule,
    ground_truth_source,
    segmentation_labels,
    strategy_rule,
)
from moransac_core.grasp_bench.protocol import (
    BenchReport,
    BenchRow,
    ProtocolConfig,
    RowResult,
    run_benchmark,
    run_round,
)
from moransac_core.grasp_bench.report import markdown, plot_rates, table_ii, table_iii
from moransac_core.grasp_bench.scenes import BenchSceneConfig, round_scene, scene_from_objects
from moransac_core.grasp_bench.settle import remove_and_settle

__all__ = [
    'BenchReport',
    'BenchRow',
    'BenchSceneConfig',
    'CupConfig',
    'LabelPicker',
    'NormalStdConfig',
    'NormalStdPicker',
    'Pick',
    'PickResult',
    'ProtocolConfig',
    'RowResult',
    'SealJudge',
    'SealVerdict',
    'centroid_rule',
    'ground_truth_source',
    'judge_seal',
    'markdown',
    'pick_normal_std',
    'plot_rates',
    'remove_and_settle',
    'round_scene',
    'run_benchmark',
    'run_round',
    'scene_from_objects',
    'segmentation_labels',
    'strategy_rule',
    'table_ii',
    'table_iii',
]
