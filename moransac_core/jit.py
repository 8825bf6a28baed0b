"""
Compiled kernels (numba) beside their numpy references.

A few loops of the frame pipeline touch every sample or every link once with a handful of
branches: the image normals, the seam split's line walks. In numpy each is a dozen passes over
arrays padded to the longest case; compiled, one pass. Each such kernel lives beside its numpy
reference in its own module and is built through :func:`kernel`:

* built on first use and cached on disk (``cache=True``: numba's ``__pycache__`` beside the
  module, or its user-wide cache where that is read-only), so a process pays the compile
  (seconds) once per installation, not per frame;
* single-threaded: the pipeline's threads (torch, scipy) already share the cores, and a
  kernel gives the same result on every machine and thread count;
* ``None`` where numba is not installed or ``MORANSAC_NO_JIT=1`` is set: the caller runs the
  numpy reference, with the same result (the tests hold each pair equal).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

__all__ = ['NO_JIT_ENV', 'kernel']

NO_JIT_ENV = 'MORANSAC_NO_JIT'
"""Set to 1 to run the numpy references instead of the compiled kernels."""

_BUILT: dict[Callable[..., Any], Callable[..., Any] | None] = {}


def kernel(build: Callable[[Any], Callable[..., Any]]) -> Callable[..., Any] | None:
    """
    Return the kernel that ``build(numba)`` returns (built once per process).

    Return None instead without numba or with ``MORANSAC_NO_JIT=1``.
    """
    if os.environ.get(NO_JIT_ENV, '') not in ('', '0'):
        return None
    if build not in _BUILT:
        try:
            import numba
        except ImportError:
            _BUILT[build] = None
        else:
            _BUILT[build] = build(numba)
    return _BUILT[build]
