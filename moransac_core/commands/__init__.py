"""
The ``moransac`` sub-commands, one module each (:mod:`moransac_core.cli` assembles them).

Each module has ``NAME`` (the sub-command), ``HELP`` (its line in ``moransac --help``),
``add_arguments(parser)`` and ``run(args) -> exit status``; :mod:`.args` holds the argument
types and the options several commands share. Heavy imports wait inside ``run``, so that
``moransac --help`` stays quick.
"""

from __future__ import annotations

from types import ModuleType

from moransac_core.commands import (
    bench,
    calibrate,
    demo,
    evaluate,
    grasp,
    grasp_bench,
    segment,
    synth,
    train,
)

__all__ = ['COMMANDS', 'command']

COMMANDS: tuple[ModuleType, ...] = (synth, segment, evaluate, train, bench, grasp, grasp_bench,
                                    calibrate, demo)
"""The sub-commands in the order ``moransac --help`` lists them."""


def command(name: str) -> ModuleType:
    """Return the module of sub-command ``name`` (``KeyError`` for an unknown one)."""
    return {module.NAME: module for module in COMMANDS}[name]
