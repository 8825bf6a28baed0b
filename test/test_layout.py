"""A pip install lays out the package the way `ros2 run` and `ros2 launch` look for it."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NODES = ('segmenter', 'grasp_planner', 'replay')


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


@pytest.mark.parametrize('node', NODES)
def test_node_executables_run_with_prefix_python(prefix: Path, node: str) -> None:
    env = dict(os.environ, PYTHONPATH=str(_site_packages(prefix)),
               PATH=f'{Path(sys.executable).parent}:{os.environ["PATH"]}')
    done = subprocess.run([str(_executables(prefix)[node])], env=env, capture_output=True,
                          text=True, timeout=60, cwd=prefix)
    assert done.returncode == 2
    assert f'moransac_ros {node}: not implemented yet' in done.stderr
    assert 'Traceback' not in done.stderr


def test_moransac_console_command_installed(prefix: Path) -> None:
    env = dict(os.environ, PYTHONPATH=str(_site_packages(prefix)))
    done = subprocess.run([str(prefix / 'bin' / 'moransac'), '--help'], env=env,
                          capture_output=True, text=True, timeout=60, cwd=prefix)
    assert done.returncode == 0
    for command in ('synth', 'segment', 'eval', 'demo'):
        assert command in done.stdout
