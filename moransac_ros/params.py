"""
ROS parameters declared from the core config dataclasses.

A :class:`ParamSpec` is one parameter: its dotted name, default, description and range.
:func:`specs_from_dataclass` derives a group (``pipeline.num_points``, ...) from a frozen
dataclass: defaults from its fields, descriptions from its ``Attributes`` docstring section,
and ranges and choices from its fields' :class:`~moransac_core.config_checks.Limits`, so
none is written twice. The dataclass stays the authority on validity: what ``ros2 param
describe`` shows is read from it; :func:`dataclass_from_params` builds the dataclass and its
``__post_init__`` rejects what is out of range.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from moransac_core.config_checks import LIMITS, Limits

__all__ = [
    'ParamSpec',
    'attribute_docs',
    'dataclass_from_params',
    'declare_parameters',
    'descriptor',
    'specs_from_dataclass',
]

T = TypeVar('T')
INT_MAX = 2**31 - 1


@dataclass(frozen=True)
class ParamSpec:
    """
    One ROS parameter.

    Attributes
    ----------
    name : dotted parameter name, e.g. ``pipeline.num_points``.
    default : bool, int, float, str, list of str (``[]``: a string array) or tuple of floats
        (a double array, e.g. a pose); fixes the parameter's type.
    description : one line for ``ros2 param describe``.
    low, high : inclusive range of an int or float parameter (None: unbounded).
    choices : allowed values of a str parameter (listed in the description).
    read_only : the value is read once at startup.
    constraint : the rule in words when a range cannot say it (an open bound: ``a finite
        number > 0``), for ``additional_constraints``.

    """

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False
    constraint: str = ''


def attribute_docs(cls: type) -> dict[str, str]:
    """Return ``{field: description}`` from the NumPy-style ``Attributes`` section of ``cls``."""
    doc = cls.__doc__ or ''
    section = re.split(r'\n\s*Attributes\s*\n\s*-+\s*\n', doc, maxsplit=1)
    docs: dict[str, str] = {}
    if len(section) < 2:
        return docs
    current = None
    for line in section[1].splitlines():
        match = re.match(r'\s*(\w+) : (.*)', line)
        if match:
            current = match.group(1)
            docs[current] = match.group(2).strip()
        elif current and line.strip():
            docs[current] += ' ' + line.strip()
        elif not line.strip() and current:
            current = None
    return docs


def specs_from_dataclass(
    prefix: str,
    cls: type,
    read_only: bool = False,
    fields: Iterable[str] | None = None,
) -> list[ParamSpec]:
    """
    Return one :class:`ParamSpec` per field of the dataclass ``cls``.

    One :class:`ParamSpec` per field of the dataclass ``cls`` (or per name in ``fields``),
    named ``prefix.field``: its default, its docstring line, and the range and choices of its
    :class:`~moransac_core.config_checks.Limits`.
    """
    defaults = cls()
    docs = attribute_docs(cls)
    specs = []
    names = None if fields is None else set(fields)
    for field in dataclasses.fields(cls):
        if names is not None and field.name not in names:
            continue
        limits: Limits | None = field.metadata.get(LIMITS)
        spec = ParamSpec(f'{prefix}.{field.name}', getattr(defaults, field.name),
                         docs.get(field.name, field.name), read_only=read_only)
        if limits is not None:
            open_bound = ((limits.low_open and limits.low is not None)
                          or (limits.high_open and limits.high is not None))
            spec = dataclasses.replace(spec, low=limits.low, high=limits.high,
                                       choices=limits.choices,
                                       constraint=limits.rule() if open_bound else '')
        specs.append(spec)
    return specs


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """Build the ParameterDescriptor of ``spec`` (description, range, read-only flag)."""
    text = spec.description
    if spec.choices:
        text += f' One of: {", ".join(spec.choices)}.'
    if spec.read_only:
        text += ' (Read at startup.)'
    result = ParameterDescriptor(description=text, read_only=spec.read_only)
    if spec.choices:  # what `ros2 param describe` shows as the constraints
        result.additional_constraints = f'One of: {", ".join(spec.choices)}'
    elif spec.constraint:  # an open bound, which the inclusive range cannot say
        result.additional_constraints = spec.constraint[0].upper() + spec.constraint[1:]
    if isinstance(spec.default, bool) or (spec.low is None and spec.high is None):
        return result  # unbounded: no range (the dataclass checks the value)
    if isinstance(spec.default, int):
        result.integer_range = [IntegerRange(
            from_value=int(spec.low if spec.low is not None else -INT_MAX),
            to_value=int(spec.high if spec.high is not None else INT_MAX), step=1)]
    elif isinstance(spec.default, float):
        result.floating_point_range = [FloatingPointRange(
            from_value=float(spec.low if spec.low is not None else -math.inf),
            to_value=float(spec.high if spec.high is not None else math.inf), step=0.0)]
    return result


def declare_parameters(node: Node, specs: Iterable[ParamSpec]) -> dict[str, Any]:
    """Declare every spec on ``node``; return ``{name: value}`` after overrides."""
    values = {}
    for spec in specs:
        if spec.default == []:  # an empty list has no type: declare it as a string array
            parameter = node.declare_parameter(spec.name, Parameter.Type.STRING_ARRAY,
                                               descriptor(spec))
            values[spec.name] = list(parameter.value or [])
        elif isinstance(spec.default, tuple):  # a double array; given back as a tuple
            parameter = node.declare_parameter(
                spec.name, [float(v) for v in spec.default], descriptor(spec))
            values[spec.name] = tuple(float(v) for v in parameter.value)
        else:
            parameter = node.declare_parameter(spec.name, spec.default, descriptor(spec))
            values[spec.name] = parameter.value
    return values


def dataclass_from_params(prefix: str, cls: type[T], values: Mapping[str, Any]) -> T:
    """Build ``cls`` from the ``prefix.*`` entries of ``values`` (ConfigError when invalid)."""
    kwargs = {field.name: values[f'{prefix}.{field.name}'] for field in dataclasses.fields(cls)
              if f'{prefix}.{field.name}' in values}
    return cls(**kwargs)
