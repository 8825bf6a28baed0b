"""Validation shared by the frozen config dataclasses: field limits declared once, checks."""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields
from typing import Any

from moransac_core.errors import ConfigError

__all__ = ['LIMITS', 'Limits', 'build_dataclass', 'check_limits', 'fail', 'field_limits',
           'is_int', 'is_number', 'limited']


def fail(owner: object, name: str, rule: str) -> None:
    """Raise ConfigError saying that ``owner.name`` must follow ``rule``."""
    value = getattr(owner, name)
    raise ConfigError(f'{type(owner).__name__}.{name} must be {rule}, got {value!r}')


def is_int(value: object) -> bool:
    """Return True for an int that is not a bool."""
    return isinstance(value, int) and not isinstance(value, bool)


def is_number(value: object) -> bool:
    """Return True for a finite int or float that is not a bool."""
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value))


def build_dataclass(cls: type, values: object, where: str,
                    prefix_config_errors: bool = False) -> Any:
    """
    Build ``cls(**values)`` after rejecting a non-mapping and unknown keys.

    The keys are named by their dotted path under ``where``; a TypeError of the constructor
    (and, with ``prefix_config_errors``, its ConfigError) becomes a ConfigError prefixed
    ``where: ``.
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


LIMITS = 'moransac.limits'
"""The key of a dataclass field's :class:`Limits` in its ``metadata``."""


@dataclass(frozen=True)
class Limits:
    """
    What a config field accepts, declared once in its metadata (:func:`limited`).

    It is read by the dataclass's ``__post_init__`` (:func:`check_limits`), by the ROS
    parameter descriptors (range, ``additional_constraints``) and by the parameter docs.

    Attributes
    ----------
    low, high : the bounds (None: unbounded on that side).
    low_open, high_open : the bound itself is excluded.
    integer : an int (not a bool) rather than a finite number.
    choices : the allowed values of a str field (then the bounds are unused).
    words : the rule as errors say it, when the default wording is too long (many choices).

    """

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    integer: bool = False
    choices: tuple[str, ...] = ()
    words: str = ''

    def accepts(self, value: object) -> bool:
        """Whether ``value`` is of the field's kind and within its bounds."""
        if self.choices:
            return isinstance(value, str) and value in self.choices
        if not (is_int(value) if self.integer else is_number(value)):
            return False
        number = float(value)  # type: ignore[arg-type]
        if self.low is not None and (number <= self.low if self.low_open else number < self.low):
            return False
        return self.high is None or (number < self.high if self.high_open
                                     else number <= self.high)

    def rule(self) -> str:
        """Return the rule in words, e.g. ``an int in [64, 1000000]`` or ``a number > 0``."""
        if self.words:
            return self.words
        if self.choices:
            return 'one of ' + ', '.join(repr(choice) for choice in self.choices)
        low, high = (None if b is None else (int(b) if self.integer else b)
                     for b in (self.low, self.high))
        bounded = low is not None and high is not None
        kind = 'an int' if self.integer else 'a number' if bounded else 'a finite number'
        if bounded:
            return (f'{kind} in {"(" if self.low_open else "["}{low}, {high}'
                    f'{")" if self.high_open else "]"}')
        if low is not None:
            return f'{kind} {">" if self.low_open else ">="} {low}'
        if high is not None:
            return f'{kind} {"<" if self.high_open else "<="} {high}'
        return kind


def limited(default: Any = MISSING, *, default_factory: Any = MISSING, **limits: Any) -> Any:
    """
    Return a dataclass ``field`` with :class:`Limits` (the keyword arguments) in its metadata.

    For example: ``num_points: int = limited(32768, low=64, high=1_000_000, integer=True)``.
    """
    metadata = {LIMITS: Limits(**limits)}
    if default_factory is not MISSING:
        return field(default_factory=default_factory, metadata=metadata)
    return field(default=default, metadata=metadata)


def field_limits(cls: type | object, name: str) -> Limits | None:
    """Return the :class:`Limits` of field ``name`` of the dataclass ``cls``, or None."""
    for item in fields(cls):  # type: ignore[arg-type]
        if item.name == name:
            return item.metadata.get(LIMITS)
    raise KeyError(f'{name} is not a field of {getattr(cls, "__name__", type(cls).__name__)}')


def check_limits(owner: object) -> None:
    """Raise ConfigError (:func:`fail`) for the first field of ``owner`` out of its limits."""
    for item in fields(owner):  # type: ignore[arg-type]
        limits = item.metadata.get(LIMITS)
        if limits is not None and not limits.accepts(getattr(owner, item.name)):
            fail(owner, item.name, limits.rule())
