"""
Lazy package exports: a package names what it offers, a module loads when one is first used.

A package ``__init__`` that imported its heavy modules eagerly would load them for anyone who
imports one light module of it (the robot layer's ``geometry.transforms``, a config's
``inference.frame``). With :func:`lazy_exports` it lists ``{name: module}`` and gets a PEP 562
``__getattr__``; type checkers see the names through imports under ``TYPE_CHECKING``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping

__all__ = ['lazy_exports']


def lazy_exports(package: str, homes: Mapping[str, str]) -> Callable[[str], object]:
    """Return the module ``__getattr__`` of ``package`` that imports ``homes[name]`` on use."""

    def getattr_(name: str) -> object:
        if name in homes:
            return getattr(importlib.import_module(homes[name]), name)
        raise AttributeError(f'module {package!r} has no attribute {name!r}')

    return getattr_
