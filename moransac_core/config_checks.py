"""Small validation helpers shared by the frozen config dataclasses."""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any

from moransac_core.errors import ConfigError


def fail(owner: object, name: str, rule: str) -> None:
    """Raise ConfigError saying that ``owner.name`` must follow ``rule``."""
    value = getattr(owner, name)
    raise ConfigError(f'{type(owner).__name__}.{name} must be {rule}, got {value!r}')


def is_int(value: object) -> bool:
    """True for an int that is not a bool."""
    return isinstance(value, int) and not isinstance(value, bool)


def is_number(value: object) -> bool:
    """True for a finite int or float that is not a bool."""
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value))


def build_dataclass(cls: type, values: object, where: str,
                    prefix_config_errors: bool = False) -> Any:
    """
    ``cls(**values)`` after rejecting a non-mapping and unknown keys, naming them by their
    dotted path under ``where``; a TypeError of the constructor (and, with
    ``prefix_config_errors``, its ConfigError) becomes a ConfigError prefixed ``where: ``.
    """
    if not isinstance(values, dict):
        raise ConfigError(f'{where} must be a mapping of {cls.__name__} fields, got '
                          f'{type(values).__name__}')
    known = [f.name for f in fields(cls)]
    unknown = sorted(str(key) for key in set(values) - set(known))
    if unknown:
        names = ', '.join(f'{where}.{key}' for key in unknown)
        raise ConfigError(f'unknown key(s) {names}; {where} takes {", ".join(known)}')
    rewrap = (TypeError, ConfigError) if prefix_config_errors else (TypeError,)
    try:
        return cls(**values)
    except rewrap as error:
        raise ConfigError(f'{where}: {error}') from error
