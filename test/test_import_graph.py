"""
The import graph keeps its direction: the library never reaches into the command line
(``moransac_core.cli``, ``moransac_core.commands``) or into the tools for tests
(``moransac_core.testing``), and loading the runtime packages loads neither.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ('moransac_core', 'moransac_ros')
COMMAND_LINE = ('moransac_core.cli', 'moransac_core.commands')
TESTING = ('moransac_core.testing',)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix('').parts)
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def _imports(path: Path) -> set[str]:
    """The moransac modules ``path`` imports (absolute and relative, at any depth)."""
    name = _module_name(path)
    package = name if path.name == '__init__.py' else name.rpartition('.')[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                parent = package.split('.')[:len(package.split('.')) - node.level + 1]
                base = '.'.join(parent + ([node.module] if node.module else []))
            found.add(base)
            found |= {f'{base}.{alias.name}' for alias in node.names}
    return {m for m in found if m.split('.')[0] in PACKAGES}


def _graph() -> dict[str, set[str]]:
    return {_module_name(path): _imports(path)
            for package in PACKAGES for path in sorted((ROOT / package).rglob('*.py'))}


def _inside(module: str, prefixes: tuple[str, ...]) -> bool:
    return any(module == p or module.startswith(p + '.') for p in prefixes)


def test_the_graph_sees_the_imports_it_checks() -> None:
    graph = _graph()
    assert 'moransac_core.commands.args' in graph['moransac_core.commands.grasp_bench']
    assert 'moransac_core.testing.ur_emulator.server' in graph[
        'moransac_core.testing.ur_emulator.__main__']


def test_no_arrow_from_the_library_into_the_command_line() -> None:
    arrows = [(module, target) for module, targets in _graph().items()
              if not _inside(module, COMMAND_LINE)
              for target in targets if _inside(target, COMMAND_LINE)]
    assert arrows == []


def test_no_arrow_into_the_test_tools_from_outside_them() -> None:
    arrows = [(module, target) for module, targets in _graph().items()
              if not _inside(module, TESTING)
              for target in targets if _inside(target, TESTING)]
    assert arrows == []


CHECK = """
import importlib, sys
for name in sys.argv[1:]:
    importlib.import_module(name)
print(sorted(m for m in sys.modules if m.startswith(('moransac_core.testing',
                                                     'moransac_core.cli',
                                                     'moransac_core.commands'))))
"""


def test_loading_every_runtime_module_loads_no_test_tool_or_command() -> None:
    runtime = [m for m in _graph() if not _inside(m, COMMAND_LINE + TESTING)
               and not m.endswith('__main__')]
    assert len(runtime) > 100 and 'moransac_core.robot.ur_rtde_robot' in runtime
    out = subprocess.run([sys.executable, '-c', CHECK, *runtime], capture_output=True,
                         text=True, check=True, cwd=ROOT).stdout.strip().splitlines()
    assert out[-1] == '[]'


def test_the_emulator_keeps_its_first_command_line() -> None:
    for module in ('moransac_core.robot.emulator', 'moransac_core.testing.ur_emulator'):
        result = subprocess.run([sys.executable, '-m', module, '--help'], capture_output=True,
                                text=True, timeout=60, cwd=ROOT)
        assert result.returncode == 0, result.stderr
        assert '--contact-z' in result.stdout and '--vacuum-never' in result.stdout


def test_the_segmenter_node_loads_no_grasping_or_robot_module() -> None:
    code = ('import sys, moransac_ros.segmenter; print(sorted(m for m in sys.modules if '
            "m.startswith(('moransac_core.grasp', 'moransac_core.robot'))))")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout.strip().splitlines()
    assert out[-1] == '[]'


@pytest.mark.parametrize('tool', ['bench', 'bench_stages', 'demo', 'soak', 'trigger'])
def test_each_ros_tool_keeps_its_first_command_line(tool: str) -> None:
    result = subprocess.run([sys.executable, '-m', f'moransac_ros.{tool}', '--help'],
                            capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f'usage: python -m moransac_ros.{tool}')


def test_the_nodes_import_no_ros_tool() -> None:
    nodes = ('segmenter', 'grasp_planner', 'replay', 'calibrate_capture')
    arrows = [(module, target) for module, targets in _graph().items()
              if module in {f'moransac_ros.{node}' for node in nodes}
              for target in targets if _inside(target, ('moransac_ros.tools',))]
    assert arrows == []


def test_the_robot_layer_loads_no_heavy_library() -> None:
    # ProcessRobot starts a worker process per connect attempt, inside bounds the connect's
    # timeouts allow for: its imports must stay those of the robot layer (a package's
    # __init__ that imported its heavy modules eagerly once added half a second to each).
    code = ('import sys, moransac_core.robot.process_robot, moransac_core.robot.ur_rtde_robot; '
            "print(sorted(m for m in ('scipy', 'open3d', 'torch', 'sklearn', 'numba') "
            'if m in sys.modules))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout.strip().splitlines()
    assert out[-1] == '[]'
