"""A pip install lays out the package the way `ros2 run` and `ros2 launch` look for it."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NODES = ('segmenter', 'grasp_planner', 'replay', 'calibrate_capture')


@pytest.fixture(scope='module')
def prefix(tmp_path_factory: pytest.TempPathFactory) -> Path:
    prefix = tmp_path_factory.mktemp('prefix')
    subprocess.run(
        [sys.executable, '-m', 'pip', 'install', '-q', '--no-deps', '--no-build-isolation',
         '--ignore-installed',  # else pip uninstalls the venv's own copy first
         '--prefix', str(prefix), str(ROOT)],
        check=True, capture_output=True, text=True)
    return prefix


def _site_packages(prefix: Path) -> Path:
    return next(prefix.glob('lib/python3*/site-packages'))


def test_ament_index_finds_package(prefix: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from ament_index_python.packages import (
        get_package_prefix,
        get_package_share_directory,
        get_packages_with_prefixes,
    )

    monkeypatch.setenv('AMENT_PREFIX_PATH', str(prefix))
    assert get_packages_with_prefixes() == {'moransac_ros': str(prefix)}
    assert get_package_prefix('moransac_ros') == str(prefix)
    share = Path(get_package_share_directory('moransac_ros'))
    assert (share / 'package.xml').is_file()
    assert {p.name for p in (share / 'config').glob('*.yaml')} >= {'segmenter.yaml'}
    assert (share / 'launch' / 'moransac.launch.py').is_file()


def _executables(prefix: Path) -> dict[str, Path]:
    # What `ros2 run` does: executable files in <prefix>/lib/<package>/.
    folder = prefix / 'lib' / 'moransac_ros'
    return {p.name: p for p in folder.iterdir()
            if p.is_file() and os.stat(p).st_mode & stat.S_IXUSR}


def test_node_executables_where_ros2_run_looks(prefix: Path) -> None:
    assert set(_executables(prefix)) == set(NODES)


# Arguments that make each node stop at startup with one error line: proves the executable
# runs the node module with the prefix's Python (the DDS tests run them for real).
STARTUP_FAILURES = {
    'segmenter': (['-p', 'method:=no-such-method'], "unknown method 'no-such-method'"),
    'grasp_planner': (['-p', 'target.max_tilt_deg:=120.0'], 'target.max_tilt_deg'),
    'replay': ([], 'no bag given'),
    'calibrate_capture': ([], 'no views folder given'),
}


@pytest.mark.parametrize('node', NODES)
def test_node_executables_run_with_prefix_python(prefix: Path, node: str) -> None:
    env = dict(os.environ, PYTHONPATH=str(_site_packages(prefix)),
               PATH=f'{Path(sys.executable).parent}:{os.environ["PATH"]}',
               ROS_DOMAIN_ID=str(10 + os.getpid() % 90))
    args, message = STARTUP_FAILURES[node]
    done = subprocess.run([str(_executables(prefix)[node]), '--ros-args', *args], env=env,
                          capture_output=True, text=True, timeout=120, cwd=prefix)
    assert done.returncode == 1, done.stderr
    errors = [line for line in done.stderr.splitlines() if '[ERROR]' in line]
    assert len(errors) == 1 and f'[{node}]: cannot start' in errors[0], done.stderr
    assert message in errors[0]
    assert 'Traceback' not in done.stderr


def test_moransac_console_command_installed(prefix: Path) -> None:
    env = dict(os.environ, PYTHONPATH=str(_site_packages(prefix)))
    done = subprocess.run([str(prefix / 'bin' / 'moransac'), '--help'], env=env,
                          capture_output=True, text=True, timeout=60, cwd=prefix)
    assert done.returncode == 0
    for command in ('synth', 'segment', 'eval', 'demo'):
        assert command in done.stdout
