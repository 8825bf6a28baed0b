"""
The CPU emulation of ``make test-avx2`` (``scripts/cpu_emulation.py``) takes effect.

These run only under ``MORANSAC_CPU_EMULATION`` (set by the script); elsewhere they skip.
Each asserts what the library itself reports, so that a switch that stopped working (a
renamed variable, a build without dispatch control) fails here instead of silently testing
the default kernels twice.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

TARGET = os.environ.get('MORANSAC_CPU_EMULATION')
SCRIPT = Path(__file__).parents[1] / 'scripts' / 'cpu_emulation.py'
avx2_only = pytest.mark.skipif(TARGET != 'avx2', reason='not under the avx2 CPU emulation')


@avx2_only
def test_torch_dispatches_avx2_kernels() -> None:
    import torch

    assert torch.backends.cpu.get_cpu_capability() == 'AVX2'
    assert torch.get_num_threads() == 1


@avx2_only
def test_numpy_dispatches_nothing_above_avx2() -> None:
    import numpy as np

    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:  # numpy < 2
        from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    above = [f for f in __cpu_dispatch__ if f.startswith('AVX512') or f == 'X86_V4']
    assert not any(__cpu_features__.get(f) for f in above), above
    assert np.ones(3).sum() == 3.0


@avx2_only
def test_onednn_runs_avx2_kernels() -> None:
    # Two threads: on one, torch runs a convolution this small without oneDNN.
    code = ('import torch; '
            'torch.nn.functional.conv2d(torch.ones(1, 16, 64, 64), torch.ones(32, 16, 1, 1))')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            env={**os.environ, 'ONEDNN_VERBOSE': '1', 'OMP_NUM_THREADS': '2'},
                            timeout=120, check=True)
    isa = [line for line in result.stdout.splitlines() if ',isa:' in line]
    assert isa and all('AVX2' in line and 'AVX-512' not in line for line in isa), isa


@avx2_only
def test_numba_compiles_for_a_cpu_without_avx512() -> None:
    pytest.importorskip('numba')
    from numba.core import config

    # What numba hands LLVM as the target CPU (its own reading of NUMBA_CPU_NAME).
    assert config.CPU_NAME == 'haswell'


@avx2_only
def test_auto_precision_is_fp32_here() -> None:
    from moransac_core.inference.precision import forget_resolved, native_bf16, resolve_precision

    forget_resolved()
    assert native_bf16()[0] is False
    assert resolve_precision('auto', 'cpu').precision == 'fp32'
    forget_resolved()


def test_the_script_prints_settings_the_libraries_know() -> None:
    result = subprocess.run([sys.executable, str(SCRIPT), 'avx2', '--print'],
                            capture_output=True, text=True, timeout=60, check=True)
    line = result.stdout.strip()
    for key in ('ATEN_CPU_CAPABILITY=avx2', 'ONEDNN_MAX_CPU_ISA=AVX2', 'OMP_NUM_THREADS=1',
                'NUMBA_CPU_NAME=haswell',
                'NPY_DISABLE_CPU_FEATURES=', 'MORANSAC_CPU_EMULATION=avx2'):
        assert key in line
    # numpy refuses unknown feature names at import: the printed ones must import cleanly.
    env = dict(os.environ, **dict(item.split('=', 1) for item in _assignments(line)))
    subprocess.run([sys.executable, '-c', 'import numpy'], env=env, timeout=60, check=True)


def _assignments(line: str) -> list[str]:
    import shlex

    return shlex.split(line)
