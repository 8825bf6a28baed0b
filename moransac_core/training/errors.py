"""Exceptions raised by :mod:`moransac_core.training`; each carries a one-line message."""

from moransac_core.errors import MoransacError

__all__ = ['TrainingError']


class TrainingError(MoransacError):
    """A training run cannot start or go on: no usable data, nothing to resume, a bad state."""
