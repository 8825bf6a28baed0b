"""``precision: auto | fp32 | bf16``: the CPU capability rule, the measurement, the configs."""

from __future__ import annotations

import logging
from collections.abc import Iterator

import pytest

from moransac_core.errors import ConfigError
from moransac_core.inference import MORansacConfig, MORansacSegmenter
from moransac_core.inference import precision as precision_module
from moransac_core.inference.precision import (
    BF16_MIN_SPEEDUP,
    PrecisionChoice,
    forget_resolved,
    native_bf16,
    resolve_precision,
)
from moransac_core.training.config import TrainConfig

NO_BF16 = {'avx2': True, 'avx512_f': True, 'avx512_bf16': False, 'amx_bf16': False}
AMX = {'avx2': True, 'avx512_f': True, 'avx512_bf16': True, 'amx_bf16': True}


@pytest.fixture(autouse=True)
def fresh_choices() -> Iterator[None]:
    forget_resolved()
    yield
    forget_resolved()


def _never() -> tuple[float, float]:
    raise AssertionError('measured although the CPU has no native bf16')


@pytest.mark.parametrize('caps, aten, environ, expected', [
    (NO_BF16, 'AVX512', {}, False),
    ({'avx2': True}, 'AVX2', {}, False),                                   # an AVX2-only EPYC
    (AMX, 'AVX512', {}, True),
    ({**NO_BF16, 'avx512_bf16': True}, 'AVX512', {}, True),                # Zen 4, Cooper Lake
    (AMX, 'AVX2', {}, False),                                              # ATEN_CPU_CAPABILITY
    (AMX, 'AVX512', {'ONEDNN_MAX_CPU_ISA': 'AVX2'}, False),
    (AMX, 'AVX512', {'ONEDNN_MAX_CPU_ISA': 'avx512_core'}, False),
    (AMX, 'AVX512', {'DNNL_MAX_CPU_ISA': 'AVX512_CORE_VNNI'}, False),
    (AMX, 'AVX512', {'ONEDNN_MAX_CPU_ISA': 'AVX512_CORE_AMX'}, True),
    (AMX, 'AVX512', {'ONEDNN_MAX_CPU_ISA': 'ALL'}, True),
])
def test_native_bf16_needs_the_instructions_and_dispatch_that_allows_them(
        caps: dict, aten: str, environ: dict, expected: bool) -> None:
    native, reason = native_bf16(caps, environ, aten)
    assert native is expected
    assert reason and '\n' not in reason


def test_native_bf16_reads_this_machine() -> None:
    native, reason = native_bf16()
    assert isinstance(native, bool) and reason


def test_auto_is_fp32_without_native_bf16_and_measures_nothing(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(precision_module, 'native_bf16', lambda: (False, 'no bf16 here'))
    choice = resolve_precision('auto', 'cpu', measure=_never)
    assert choice == PrecisionChoice('fp32', 'auto', 'no bf16 here')
    assert not choice.bf16


@pytest.mark.parametrize('fp32_s, bf16_s, expected', [
    (1.0, 0.5, 'bf16'),                                 # native and twice as fast
    (1.0, 1.0 / BF16_MIN_SPEEDUP, 'bf16'),              # just fast enough
    (1.0, 0.95, 'fp32'),                                # within noise: not worth it
    (0.6, 2.8, 'fp32'),                                 # emulated: 4-5x slower
])
def test_auto_keeps_bf16_only_when_the_measurement_agrees(
        fp32_s: float, bf16_s: float, expected: str) -> None:
    calls = []

    def measure() -> tuple[float, float]:
        calls.append(1)
        return fp32_s, bf16_s

    choice = resolve_precision('auto', 'cpu', measure=measure,
                               capability=lambda: (True, 'the CPU has amx_bf16'))
    assert choice.precision == expected
    assert calls == [1]
    assert 'fp32' in choice.reason and 'bf16' in choice.reason


@pytest.mark.parametrize('requested', ['fp32', 'bf16'])
def test_explicit_precisions_are_taken_as_given(requested: str) -> None:
    choice = resolve_precision(requested, 'cpu', measure=_never,
                               capability=lambda: (False, 'unused'))
    assert choice.precision == requested and choice.requested == requested


def test_auto_is_resolved_and_logged_once(caplog: pytest.LogCaptureFixture) -> None:
    calls = []

    def capability() -> tuple[bool, str]:
        calls.append(1)
        return False, 'no bf16 here'

    with caplog.at_level(logging.INFO, logger='moransac_core.inference.precision'):
        first = resolve_precision('auto', 'cpu', capability=capability)
        second = resolve_precision('auto', 'cpu', capability=capability)
    assert first == second and calls == [1]
    name = 'moransac_core.inference.precision'
    lines = [r.getMessage() for r in caplog.records if r.name == name]
    assert lines == ['precision auto -> fp32 on cpu: no bf16 here']


def test_unknown_precision_is_refused() -> None:
    with pytest.raises(ValueError, match='precision must be one of'):
        resolve_precision('fp16')


def test_inference_config_precision_and_the_deprecated_bf16_flag() -> None:
    assert MORansacConfig().precision == 'auto'
    assert MORansacConfig(bf16=True).precision == 'bf16'
    assert MORansacConfig(bf16=False).precision == 'fp32'
    assert MORansacConfig(precision='fp32', bf16=False).precision == 'fp32'
    with pytest.raises(ConfigError, match='precision'):
        MORansacConfig(precision='fp16')
    with pytest.raises(ConfigError, match='bf16'):
        MORansacConfig(precision='fp32', bf16=True)
    with pytest.raises(ConfigError, match='bf16'):
        MORansacConfig(bf16='yes')


def test_train_config_precision_and_the_deprecated_autocast_flag() -> None:
    assert TrainConfig().precision == 'auto'
    assert TrainConfig(autocast_bf16=True).precision == 'bf16'
    assert TrainConfig(autocast_bf16=False).precision == 'fp32'
    assert TrainConfig.from_dict({'precision': 'bf16'}).precision == 'bf16'
    assert TrainConfig.from_dict(TrainConfig(precision='fp32').to_dict()).precision == 'fp32'
    with pytest.raises(ConfigError, match='precision'):
        TrainConfig(precision='half')
    with pytest.raises(ConfigError, match='autocast_bf16'):
        TrainConfig(precision='fp32', autocast_bf16=True)


def test_segmenter_auto_follows_the_capability_and_the_measurement(
        monkeypatch: pytest.MonkeyPatch) -> None:
    import moransac_core.inference.mo_ransac as pipeline

    monkeypatch.setattr(precision_module, 'native_bf16', lambda: (False, 'mocked: no bf16'))
    monkeypatch.setattr(pipeline, 'measure_forward', lambda run, repeats: _never())
    segmenter = MORansacSegmenter(MORansacConfig())
    assert segmenter.precision == PrecisionChoice('fp32', 'auto', 'mocked: no bf16')

    forget_resolved()
    monkeypatch.setattr(precision_module, 'native_bf16', lambda: (True, 'mocked: amx_bf16'))
    timed = []

    def fast_bf16(run: object, repeats: int) -> tuple[float, float]:
        timed.append(run)
        return 0.5, 0.2

    monkeypatch.setattr(pipeline, 'measure_forward', fast_bf16)
    assert MORansacSegmenter(MORansacConfig()).precision.precision == 'bf16'
    assert len(timed) == 1

    forget_resolved()
    monkeypatch.setattr(pipeline, 'measure_forward', lambda run, repeats: (0.5, 2.0))
    assert MORansacSegmenter(MORansacConfig()).precision.precision == 'fp32'


def test_the_measurement_runs_the_network_in_both_precisions() -> None:
    import torch

    segmenter = MORansacSegmenter(MORansacConfig(precision='fp32', torch_threads=1))
    network = segmenter._network
    assert network is not None
    threads = torch.get_num_threads()
    fp32_s, bf16_s = network._measure()
    assert fp32_s > 0 and bf16_s > 0
    assert torch.get_num_threads() == threads


def test_no_network_no_precision() -> None:
    assert MORansacSegmenter(MORansacConfig(variant='fps-postprocess')).precision is None


def test_training_auto_measures_one_batch_only_with_native_bf16(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from pathlib import Path

    import torch

    import moransac_core.training.trainer as trainer
    from moransac_core.model import DPCNet
    from moransac_core.training import load_train_config
    from moransac_core.training.data import TrainingSamples, collate_samples, resolve_sources

    config = load_train_config(Path(__file__).parents[1] / 'config/train/smoke.yaml')
    assert config.precision == 'auto'
    device = torch.device('cpu')
    model = DPCNet(config.model).train()
    dataset = TrainingSamples(resolve_sources(config.data, None), config)
    batches = []

    def make_batch() -> object:
        batches.append(1)
        return collate_samples([dataset[0]])

    monkeypatch.setattr(precision_module, 'native_bf16', lambda: (False, 'mocked: no bf16'))
    choice = trainer.training_precision(config, device, model, make_batch)
    assert choice.precision == 'fp32' and batches == []

    forget_resolved()
    monkeypatch.setattr(precision_module, 'native_bf16', lambda: (True, 'mocked: amx_bf16'))
    monkeypatch.setattr(trainer, 'measure_forward', lambda run, repeats: (0.9, 2.7))
    choice = trainer.training_precision(config, device, model, make_batch)
    assert choice.precision == 'fp32' and batches == [1]
    assert model.training  # the measurement restores train mode

    forget_resolved()
    seen = []

    def measure(run: object, repeats: int) -> tuple[float, float]:
        run(True)  # one real bf16 pass over the batch
        seen.append(1)
        return 0.9, 0.3

    monkeypatch.setattr(trainer, 'measure_forward', measure)
    assert trainer.training_precision(config, device, model, make_batch).precision == 'bf16'
    assert seen == [1] and model.training
