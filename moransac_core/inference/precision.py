"""
The compute precision of the DPC network: ``auto``, ``fp32`` or ``bf16``, chosen by the CPU.

bfloat16 autocast only pays where the processor multiplies bf16 natively: AMX-BF16 (Intel
Sapphire Rapids and later) or AVX512_BF16 (Cooper Lake, AMD Zen 4 and later). Elsewhere oneDNN
and ATen emulate it by converting to float32 around every kernel, and a forward pass runs
several times slower than plain float32 (4-5x measured on a 2-core AVX2-only AMD EPYC).

``auto`` therefore resolves in two steps, once per process and device:

1. :func:`native_bf16` asks the CPU (torch's cpuinfo query) and the kernel dispatch limits in
   force (``ATEN_CPU_CAPABILITY``, ``ONEDNN_MAX_CPU_ISA``): without native bf16 it is
   ``fp32``, and nothing is measured.
2. With native bf16, a short measurement at load time (:func:`measure_forward`) runs the
   caller's network a few times in each precision; ``bf16`` is kept only when it is faster
   than float32 by a clear margin (:data:`BF16_MIN_SPEEDUP`).

The choice is logged once (logger ``moransac_core.inference.precision``, INFO). ``fp32`` and
``bf16`` are taken as given. On a CUDA device ``auto`` is ``bf16`` when the GPU supports it (Ampere
and later).
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = [
    'BF16_MIN_SPEEDUP',
    'PRECISIONS',
    'PrecisionChoice',
    'autocast',
    'forget_resolved',
    'measure_forward',
    'native_bf16',
    'resolve_precision',
]

PRECISIONS = ('auto', 'fp32', 'bf16')
"""``auto``: bf16 where the CPU has native bf16 and a measurement agrees, else fp32."""

BF16_MIN_SPEEDUP = 1.15
"""``auto`` keeps bf16 only when float32 takes at least this many times as long."""

_ONEDNN_BF16_ISAS = (
    'AVX512_CORE_BF16', 'AVX512_CORE_FP16', 'AVX512_CORE_AMX', 'AVX512_CORE_AMX_FP16',
    'AVX10_1_512', 'AVX10_1_512_AMX', 'AVX10_1_512_AMX_FP16', 'AVX10_2_512',
    'AVX10_2_512_AMX_2', 'ALL', 'DEFAULT')
"""``ONEDNN_MAX_CPU_ISA`` values that still let oneDNN use native bf16 instructions (the
oneDNN "CPU Dispatcher Control" table; ``DEFAULT``/``ALL`` lift no limit)."""

_ATEN_BF16_CAPABILITIES = ('AVX512',)
"""ATen kernel levels (``torch.backends.cpu.get_cpu_capability()``) with bf16 kernels."""

_LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class PrecisionChoice:
    """
    The precision a network runs in, and why.

    Attributes
    ----------
    precision : ``fp32`` or ``bf16``.
    requested : What was asked for (one of :data:`PRECISIONS`).
    reason : One line: the capability found, or the measurement.

    """

    precision: str
    requested: str
    reason: str

    @property
    def bf16(self) -> bool:
        """Whether the network runs under bfloat16 autocast."""
        return self.precision == 'bf16'


def native_bf16(capabilities: dict[str, Any] | None = None,
                environ: dict[str, str] | None = None,
                aten_capability: str | None = None) -> tuple[bool, str]:
    """
    Whether the CPU computes bfloat16 natively under the dispatch limits in force.

    ``capabilities`` defaults to ``torch.cpu.get_capabilities()`` (cpuinfo flags such as
    ``amx_bf16``, ``avx512_bf16``), ``environ`` to ``os.environ`` and ``aten_capability`` to
    ``torch.backends.cpu.get_cpu_capability()``; each can be given to test the rule. Returns
    the answer and one line saying why.
    """
    import torch

    caps = dict(torch.cpu.get_capabilities()) if capabilities is None else capabilities
    env = os.environ if environ is None else environ
    flags = [name for name in ('amx_bf16', 'avx512_bf16') if caps.get(name)]
    if not flags:
        return False, 'the CPU has no native bf16 (neither AMX-BF16 nor AVX512_BF16)'
    level = (torch.backends.cpu.get_cpu_capability() if aten_capability is None
             else aten_capability)
    if level.upper() not in _ATEN_BF16_CAPABILITIES:
        return False, (f'the CPU has {"+".join(flags)} but ATen dispatches {level} kernels '
                       '(ATEN_CPU_CAPABILITY)')
    isa = env.get('ONEDNN_MAX_CPU_ISA') or env.get('DNNL_MAX_CPU_ISA')
    if isa and isa.strip().upper() not in _ONEDNN_BF16_ISAS:
        return False, (f'the CPU has {"+".join(flags)} but oneDNN is limited to {isa} '
                       '(ONEDNN_MAX_CPU_ISA)')
    return True, f'the CPU has {"+".join(flags)}'


def measure_forward(run: Callable[[bool], object], repeats: int = 3) -> tuple[float, float]:
    """
    Median seconds of ``run(bf16)`` for ``bf16`` False and True, after one warm-up each.

    ``run`` performs one forward pass (under bf16 autocast when its argument is True). The
    two precisions alternate, so that a busy neighbour slows both alike.
    """
    for bf16 in (False, True):
        run(bf16)
    times: dict[bool, list[float]] = {False: [], True: []}
    for _ in range(repeats):
        for bf16 in (False, True):
            start = time.perf_counter()
            run(bf16)
            times[bf16].append(time.perf_counter() - start)
    return (sorted(times[False])[repeats // 2], sorted(times[True])[repeats // 2])


_RESOLVED: dict[tuple[str, str], PrecisionChoice] = {}


def resolve_precision(requested: str, device: str = 'cpu',
                      measure: Callable[[], tuple[float, float]] | None = None,
                      capability: Callable[[], tuple[bool, str]] | None = None,
                      cache_key: str = '') -> PrecisionChoice:
    """
    Choose the precision to run in for ``requested`` (one of :data:`PRECISIONS`) on ``device``.

    For ``auto`` on a CPU: ``capability()`` (default :func:`native_bf16`) decides whether
    bf16 is possible; if so ``measure()`` (seconds of one fp32 and one bf16 forward pass,
    e.g. from :func:`measure_forward`) decides whether it is faster by
    :data:`BF16_MIN_SPEEDUP`; without ``measure`` bf16 is kept on the capability alone.
    ``auto`` is resolved and logged once per ``(device, cache_key)`` in a process.
    """
    if requested not in PRECISIONS:
        raise ValueError(f'precision must be one of {PRECISIONS}, got {requested!r}')
    if requested != 'auto':
        return PrecisionChoice(requested, requested, 'as configured')
    key = (device, cache_key)
    if key in _RESOLVED:
        return _RESOLVED[key]
    choice = _resolve_auto(device, measure, capability)
    _RESOLVED[key] = choice
    _LOG.info('precision auto -> %s on %s: %s', choice.precision, device, choice.reason)
    return choice


def _resolve_auto(device: str, measure: Callable[[], tuple[float, float]] | None,
                  capability: Callable[[], tuple[bool, str]] | None) -> PrecisionChoice:
    import torch

    if torch.device(device).type == 'cuda':
        if torch.cuda.is_available() and torch.cuda.is_bf16_supported():
            return PrecisionChoice('bf16', 'auto', 'the GPU supports bf16')
        return PrecisionChoice('fp32', 'auto', 'the GPU has no bf16')
    if torch.device(device).type != 'cpu':
        return PrecisionChoice('fp32', 'auto', f'{device}: fp32 off the CPU and CUDA')
    native, why = (capability or native_bf16)()
    if not native:
        return PrecisionChoice('fp32', 'auto', why)
    if measure is None:
        return PrecisionChoice('bf16', 'auto', f'{why} (not measured)')
    fp32_s, bf16_s = measure()
    timing = f'forward pass fp32 {1e3 * fp32_s:.0f} ms, bf16 {1e3 * bf16_s:.0f} ms'
    if bf16_s * BF16_MIN_SPEEDUP <= fp32_s:
        return PrecisionChoice('bf16', 'auto', f'{why}; {timing}')
    return PrecisionChoice('fp32', 'auto', f'{why}, but bf16 is not faster: {timing}')


def forget_resolved() -> None:
    """Drop the per-process ``auto`` choices (for tests)."""
    _RESOLVED.clear()


def autocast(device_type: str, bf16: bool) -> Any:
    """``torch.autocast`` to bfloat16 when ``bf16``, else a context that changes nothing."""
    import torch

    return torch.autocast(device_type, dtype=torch.bfloat16, enabled=bf16)
