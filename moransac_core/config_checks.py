"""Small validation helpers shared by the frozen config dataclasses."""

from __future__ import annotations

import math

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
