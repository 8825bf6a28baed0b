"""
Suction targets for frame files, one at a time or as a JSON-lines service.

The two forms: ``moransac grasp FRAME.npz`` and ``moransac grasp --serve``.

A request is a JSON object ``{"frame": "<path to a frame .npz>"}`` on one line; the answer is
one line, ``{"ok": true, "point": [x, y, z], "normal": [nx, ny, nz], "cluster": k, ...}`` in
the camera frame (metres; ``normal`` is the unit approach axis pointing from the surface
towards the camera) or ``{"ok": false, "reason": "..."}``. A bad request gets its answer and
the service goes on; the segmenter (and its network weights) loads once.

``method`` may also be SuctionNet-1Billion's training-free normal-STD baseline
(``suctionnet-normal-std``, :mod:`moransac_core.grasp_bench.normal_std`), so the paper's
Table III comparison runs on any frame: it picks the flattest pixel with no segmentation, so
its answer has ``cluster``, ``height_m`` and ``strategy`` null and adds ``region`` (the
ground-truth object bounding box where the frame has ``objects``, else the whole image). It
has no strategy: a config with another than the default one is refused.
"""

from __future__ import annotations

import json
import logging
import time
import traceback
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from moransac_core.errors import ConfigError, MoransacError
from moransac_core.grasp.config import GraspConfig
from moransac_core.grasp.select import select_grasp_in_frame
from moransac_core.inference.frame import PipelineConfig, segment_frame
from moransac_core.io.frames import Frame, load_frame

__all__ = ['GraspService', 'serve']

log = logging.getLogger(__name__)


def _rounded(values: Any) -> list[float]:
    return [round(float(v), 6) + 0.0 for v in values]  # + 0.0: no -0.0 in the JSON


class GraspService:
    """A segmenter and a target rule, loaded once; :meth:`answer` serves one request."""

    def __init__(self, method: str, config: GraspConfig | None = None,
                 pipeline: PipelineConfig | None = None, seed: int = 0,
                 weights_path: str | Path | None = None, precision: str = 'auto') -> None:
        from moransac_core.grasp_bench.normal_std import METHOD as NORMAL_STD
        from moransac_core.inference.methods import make_segmenter

        self.method = method
        self.config = config if config is not None else GraspConfig()
        self.pipeline = pipeline if pipeline is not None else PipelineConfig()
        if method == NORMAL_STD:
            default = GraspConfig().strategy
            if self.config.strategy != default:
                raise ConfigError(f'strategy {self.config.strategy} does not apply to '
                                  f'{NORMAL_STD}: it picks by its own score, with no '
                                  f'segments (leave the strategy at {default})')
            self.segmenter = None  # the pipeline, weights and strategy options do not apply
            return
        self.segmenter = make_segmenter(method, seed=seed, weights=weights_path,
                                        precision=precision)

    def grasp_frame(self, frame: Frame) -> dict[str, Any]:
        """Return the answer for one loaded frame."""
        if self.segmenter is None:
            return self._normal_std(frame)
        start = time.perf_counter()
        result = segment_frame(frame, self.segmenter, self.pipeline)
        selection = select_grasp_in_frame(frame, result.labels, self.config,
                                          result.valid_points(frame))
        seconds = round(time.perf_counter() - start, 4)
        best = selection.best
        if best is None:
            return {'ok': False, 'reason': f'no suction target: {selection.reason}',
                    'seconds': seconds}
        return {'ok': True, 'point': _rounded(best.point), 'normal': _rounded(best.normal),
                'cluster': best.cluster, 'score': round(best.score, 6),
                'height_m': round(best.height_m, 6), 'strategy': self.config.strategy,
                'method': self.method, 'seconds': seconds}

    def _normal_std(self, frame: Frame) -> dict[str, Any]:
        from moransac_core.grasp_bench.normal_std import NormalStdConfig, pick_normal_std

        # The original's region is the ground-truth object mask's bounding box; a frame
        # without ground truth (a camera's) leaves the whole image, the table included.
        region = 'object_bbox' if frame.objects is not None else 'image'
        start = time.perf_counter()
        pick, reason, _ = pick_normal_std(frame, NormalStdConfig(region=region))
        seconds = round(time.perf_counter() - start, 4)
        if pick is None:
            return {'ok': False, 'reason': f'no suction target: {reason}', 'seconds': seconds}
        # pick.normal faces -z (the original orients to (0, 0, -1)); the answer's normal faces
        # the camera centre, as the planes' do. They differ only on a surface seen edge-on
        # near the image border.
        normal = -pick.normal if float(pick.normal @ pick.point) > 0 else pick.normal
        return {'ok': True, 'point': _rounded(pick.point), 'normal': _rounded(normal),
                'cluster': None, 'score': round(pick.score, 6), 'height_m': None,
                'strategy': None, 'method': self.method, 'region': region,
                'seconds': seconds}

    def grasp_path(self, path: str | Path) -> dict[str, Any]:
        """Return the answer for a frame file; a file that cannot be read gets ``ok: false``."""
        try:
            frame = load_frame(path)
        except MoransacError as exc:
            return {'ok': False, 'reason': str(exc)}
        return self.grasp_frame(frame)

    def answer(self, line: str) -> dict[str, Any]:
        """Return the answer to one request line."""
        try:
            request = json.loads(line)
        except json.JSONDecodeError as exc:
            return {'ok': False, 'reason': f'not a JSON object: {exc}'}
        if not isinstance(request, dict) or not isinstance(request.get('frame'), str):
            return {'ok': False, 'reason': 'a request is {"frame": "<path to a frame .npz>"}'}
        return self.grasp_path(request['frame'])


def serve(service: GraspService, lines: Iterable[str], write: Callable[[str], object]) -> int:
    """
    Answer every non-blank line of ``lines`` with one JSON line through ``write``.

    Unexpected errors are logged with their traceback and answered ``ok: false``; the loop
    ends at the end of input. Returns the number of requests answered.
    """
    answered = 0
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            reply = service.answer(line)
        except Exception as exc:  # one bad frame must not end the service
            log.error('request %d failed:\n%s', number, traceback.format_exc())
            reply = {'ok': False, 'reason': f'internal error: {type(exc).__name__}: {exc}'}
        write(json.dumps(reply) + '\n')
        answered += 1
        log.info('request %d: %s', number, 'ok' if reply['ok'] else reply['reason'])
    return answered
