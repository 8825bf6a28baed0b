"""Exceptions raised by moransac_core; each carries a one-line, user-facing message."""

__all__ = ['ConfigError', 'FrameError', 'MethodUnavailableError', 'MoransacError']


class MoransacError(Exception):
    """Base class of every error moransac_core raises on purpose."""


class FrameError(MoransacError):
    """A frame file or array set is missing, malformed or physically implausible."""


class ConfigError(MoransacError, ValueError):
    """A configuration value is out of range or of the wrong type."""


class MethodUnavailableError(MoransacError):
    """A segmentation method exists by name but cannot run in this build."""
