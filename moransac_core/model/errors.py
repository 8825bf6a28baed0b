"""Exceptions raised by :mod:`moransac_core.model`; each carries a one-line message."""

from moransac_core.errors import MoransacError

__all__ = ['CheckpointError']


class CheckpointError(MoransacError):
    """A DPC checkpoint is missing, unreadable, not a moransac checkpoint, or does not fit."""
