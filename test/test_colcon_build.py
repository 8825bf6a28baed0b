"""
The package as a ROS user installs it: ``package.xml`` names every dependency ``rosdep``
installs (the rest are pip-only and documented), and ``colcon build`` of a copy of the
repository installs a ``segmenter`` that starts from that install.
"""

from __future__ import annotations

import ast
import importlib.util
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = 'moransac_ros'

ROSDEP_KEYS = {
    'PIL': 'python3-pil', 'cv2': 'python3-opencv', 'matplotlib': 'python3-matplotlib',
    'numba': 'python3-numba', 'numpy': 'python3-numpy', 'scipy': 'python3-scipy',
    'sklearn': 'python3-sklearn', 'tqdm': 'python3-tqdm', 'yaml': 'python3-yaml',
    'threadpoolctl': 'python3-sklearn',  # scikit-learn's own dependency, everywhere
}
"""Third-party imports that rosdep installs, by their rosdep key."""
PIP_ONLY = {'torch': 'torch', 'open3d': 'open3d', 'maxflow': 'PyMaxflow',
            'fpsample': 'fpsample', 'rosbags': 'rosbags', 'onnx': 'onnx',
            'onnxruntime': 'onnxruntime', 'rtde_control': 'ur_rtde', 'rtde_io': 'ur_rtde',
            'rtde_receive': 'ur_rtde'}
"""Imports no rosdep key installs: the pip distributions the README's ROS section lists."""


def _third_party_imports() -> set[str]:
    names: set[str] = set()
    for package in ('moransac_core', 'moransac_ros'):
        for path in (ROOT / package).rglob('*.py'):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    names.update(alias.name.split('.')[0] for alias in node.names)
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names.add(node.module.split('.')[0])
    return {n for n in names if n not in sys.stdlib_module_names
            and not n.startswith('moransac')}


def _dependencies() -> set[str]:
    root = ElementTree.parse(ROOT / 'package.xml').getroot()
    return {e.text.strip() for tag in ('depend', 'exec_depend') for e in root.iter(tag)
            if e.text}


def test_every_import_is_a_package_xml_dependency_or_documented_pip_only() -> None:
    depends = _dependencies()
    missing = {}
    for name in sorted(_third_party_imports()):
        if name in PIP_ONLY:
            continue
        key = ROSDEP_KEYS.get(name, name)  # a ROS package's module is its package name
        if key not in depends:
            missing[name] = key
    assert not missing, f'imports without a package.xml dependency: {missing}'
    # What the launch file runs, and the TF messages the grasp planner imports when present.
    assert {'launch', 'launch_ros', 'rviz2', 'tf2_msgs', 'rosgraph_msgs'} <= depends
    readme = (ROOT / 'README.md').read_text()
    ros = readme[readme.index('## ROS 2 (Jazzy)'):]
    undocumented = sorted({d for d in PIP_ONLY.values() if d not in ros})
    assert not undocumented, f'pip-only, not in the README ROS section: {undocumented}'


def _colcon_missing() -> str | None:
    for module in ('colcon_core', 'colcon_ros'):
        if importlib.util.find_spec(module) is None:
            return f'{module} is not installed (pip install colcon-core colcon-ros)'
    return None


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``colcon build`` of a copy of the repository's package files; the install folder."""
    if (why := _colcon_missing()) is not None:
        pytest.skip(why)
    workspace = tmp_path_factory.mktemp('colcon')
    source = workspace / 'src' / PACKAGE
    source.mkdir(parents=True)
    for name in ('setup.py', 'setup.cfg', 'package.xml', 'resource', 'config', 'launch',
                 'moransac_core', 'moransac_ros'):
        copy = shutil.copytree if (ROOT / name).is_dir() else shutil.copy2
        copy(ROOT / name, source / name, **({'ignore': shutil.ignore_patterns(
            '__pycache__', '*.egg-info')} if (ROOT / name).is_dir() else {}))
    build = subprocess.run(
        [sys.executable, '-c', 'import sys; from colcon_core.command import main; '
         'sys.exit(main())', 'build', '--base-paths', 'src'],
        cwd=workspace, capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    return workspace / 'install'


def _run_installed(install: Path, path: str) -> subprocess.CompletedProcess:
    """The installed segmenter with a bad method, as a shell that sourced the install runs it."""
    prefix = install / PACKAGE
    site = prefix / 'lib' / f'python{sys.version_info.major}.{sys.version_info.minor}' / \
        'site-packages'
    env = {k: v for k, v in os.environ.items() if k not in ('PYTHONPATH', 'VIRTUAL_ENV')}
    env.update(PATH=path, PYTHONPATH=str(site), AMENT_PREFIX_PATH=str(prefix),
               ROS_DOMAIN_ID=str(10 + os.getpid() % 90))
    return subprocess.run([str(prefix / 'lib' / PACKAGE / 'segmenter'), '--ros-args', '-p',
                           'method:=no-such-method'], env=env, capture_output=True, text=True,
                          timeout=120, cwd=install.parent)


def _assert_one_error_line(run: subprocess.CompletedProcess) -> None:
    output = (run.stdout + run.stderr).strip()
    assert run.returncode == 1, output
    assert "unknown method 'no-such-method'" in output and len(output.splitlines()) == 1, output


def test_colcon_installs_the_executables_and_share(colcon_install: Path) -> None:
    prefix = colcon_install / PACKAGE
    for node in ('segmenter', 'grasp_planner', 'replay', 'calibrate_capture', 'moransac'):
        assert os.access(prefix / 'lib' / PACKAGE / node, os.X_OK), node
    share = prefix / 'share' / PACKAGE
    for name in ('package.xml', 'launch/moransac.launch.py', 'config/robot.yaml'):
        assert (share / name).is_file(), name
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE).is_file()


def test_installed_segmenter_starts_with_the_build_python_first_on_path(
        colcon_install: Path) -> None:
    # A shell that sourced the install from the environment colcon ran in.
    path = os.pathsep.join([str(Path(sys.executable).parent), os.environ.get('PATH', '')])
    _assert_one_error_line(_run_installed(colcon_install, path))


def test_installed_segmenter_runs_the_interpreter_it_was_built_with(
        colcon_install: Path) -> None:
    # Another python3 first on PATH (an activated environment, the system's): the launcher
    # must still run the interpreter colcon built it with, not this stand-in.
    other = colcon_install.parent / 'other-python'
    other.mkdir(exist_ok=True)
    (other / 'python3').write_text('#!/bin/sh\necho "not the build interpreter" >&2\nexit 3\n')
    (other / 'python3').chmod(0o755)
    _assert_one_error_line(_run_installed(colcon_install, os.pathsep.join(
        [str(other), os.environ.get('PATH', '')])))
