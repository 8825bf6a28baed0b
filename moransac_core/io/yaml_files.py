"""YAML files read with one clear error line for every way they can be bad."""

from __future__ import annotations

from pathlib import Path

from moransac_core.errors import ConfigError

__all__ = ['read_yaml']


def read_yaml(path: str | Path, what: str) -> object:
    """
    Return the parsed contents of the YAML file ``path`` (None when empty).

    An unreadable file, one that is not UTF-8 text, or invalid YAML raises
    :class:`~moransac_core.errors.ConfigError`: one line naming the file, ``what`` it should
    have been (e.g. ``'the robot config'``) and the problem.
    """
    import yaml

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as error:
        raise ConfigError(f'{path}: cannot read {what} ({error.strerror})') from error
    except UnicodeDecodeError as error:
        raise ConfigError(f'{path}: not a text (UTF-8) YAML file ({error.reason} at byte '
                          f'{error.start})') from error
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as error:
        message = str(error).strip()
        first = message.splitlines()[0] if message else type(error).__name__
        raise ConfigError(f'{path}: not valid YAML ({first})') from error
