"""
Write ``docs/PARAMETERS.md``, every node's parameters.

``docs/PARAMETERS.md``: every node's parameters, written from the same specs the nodes
declare (defaults and descriptions from the core dataclasses, ranges and choices from their
fields' limits), so the page cannot drift from the code (``test/test_param_docs.py``).

    python -m moransac_ros.tools.param_docs > docs/PARAMETERS.md
"""

from __future__ import annotations

import sys
from collections.abc import Callable

from moransac_ros.params import ParamSpec, descriptor

__all__ = ['main', 'parameter_page', 'rule']


def _specs() -> dict[str, Callable[[], list[ParamSpec]]]:
    from moransac_ros.calibrate_capture import calibrate_capture_specs
    from moransac_ros.grasp_planner import grasp_planner_specs
    from moransac_ros.replay import replay_specs
    from moransac_ros.segmenter import segmenter_specs

    return {'segmenter': segmenter_specs, 'grasp_planner': grasp_planner_specs,
            'replay': replay_specs, 'calibrate_capture': calibrate_capture_specs}


def _number(value: float) -> str:
    return f'{value:g}' if isinstance(value, float) else str(value)


def rule(spec: ParamSpec) -> str:
    """Return what the parameter accepts, as ``ros2 param describe`` shows it."""
    described = descriptor(spec)
    if described.additional_constraints:
        return described.additional_constraints
    if isinstance(spec.default, bool) or (spec.low is None and spec.high is None):
        return ''  # no range (descriptor declares none either)
    if spec.high is None:
        return f'>= {_number(spec.low)}'
    if spec.low is None:
        return f'<= {_number(spec.high)}'
    return f'[{_number(spec.low)}, {_number(spec.high)}]'


def _default(value: object) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (tuple, list)):
        return '[' + ', '.join(_number(v) if isinstance(v, float) else str(v)
                               for v in value) + ']'
    if isinstance(value, float):
        return _number(value)
    return f"'{value}'" if isinstance(value, str) else str(value)


def parameter_page() -> str:
    """Return the whole page, a table a node."""
    lines = ['# Node parameters', '',
             'Written by `python -m moransac_ros.tools.param_docs` from the specs the nodes '
             'declare; defaults and descriptions come from the core config dataclasses, '
             "ranges and choices from their fields' limits "
             '(`moransac_core.config_checks.limited`). "startup": read once at start '
             '(read-only).', '']
    for node, specs in _specs().items():
        lines += [f'## {node}', '', '| parameter | default | accepts | startup | what |',
                  '|---|---|---|---|---|']
        for spec in specs():
            text = spec.description.replace('|', '\\|')
            lines.append(f'| `{spec.name}` | `{_default(spec.default)}` | '
                         f'{rule(spec).replace("|", "/")} | '
                         f'{"yes" if spec.read_only else ""} | {text} |')
        lines.append('')
    return '\n'.join(lines)


def main() -> int:
    sys.stdout.write(parameter_page())
    return 0


if __name__ == '__main__':
    sys.exit(main())
