"""
Writing a solved hand-eye into the robot's YAML, in place.

Only the ``hand_eye:`` block changes: its ``translation_m``, ``quaternion_xyzw`` and
``calibrated`` lines are replaced (a trailing comment on them is kept), missing ones are added
at the end of the block, and one comment line above ``translation_m`` says when, how and how
well it was calibrated (an earlier such line is replaced). Every other line, comment and
blank line stays as it was. The file is checked before (it must already load) and after (it
must load and hold exactly what was solved, else the original is put back).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from moransac_core.errors import ConfigError
from moransac_core.robot.config import HandEye, load_robot_config

__all__ = ['STAMP_PREFIX', 'hand_eye_from_matrix', 'update_hand_eye_text', 'write_hand_eye']

STAMP_PREFIX = '# calibrated '
"""The calibration comment line starts so (after the indent); it ends ``moransac calibrate``."""

_STAMP = re.compile(r'^\s*# calibrated .*moransac calibrate')
_KEY_ORDER = ('translation_m', 'quaternion_xyzw', 'calibrated')


def _number(value: float, digits: int) -> str:
    text = f'{value:.{digits}f}'.rstrip('0')
    text = text + '0' if text.endswith('.') else text
    return '0.0' if text == '-0.0' else text


def hand_eye_from_matrix(T_tcp_cam: np.ndarray) -> HandEye:
    """
    Return the calibrated :class:`HandEye` of a (4, 4) ``T_tcp_cam``, rounded as the YAML does.

    The YAML stores it to 0.1 micrometre, 1e-9 of the quaternion, ``w >= 0``.
    """
    from scipy.spatial.transform import Rotation

    T = np.asarray(T_tcp_cam, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ConfigError('T_tcp_cam must be a finite (4, 4) transform')
    q = Rotation.from_matrix(T[:3, :3]).as_quat()
    q = -q if q[3] < 0 else q
    q = q / np.linalg.norm(q)
    return HandEye(tuple(float(_number(v, 7)) for v in T[:3, 3]),
                   tuple(float(_number(v, 9)) for v in q), True)


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip(' '))


def _is_content(line: str) -> bool:
    stripped = line.strip()
    return bool(stripped) and not stripped.startswith('#')


def _split_comment(rest: str) -> tuple[str, str]:
    """``' [1, 2]  # note'`` -> (``'[1, 2]'``, ``'  # note'``); values hold no ``#``."""
    index = rest.find('#')
    if index < 0:
        return rest.strip(), ''
    return rest[:index].strip(), '  ' + rest[index:].rstrip()


def update_hand_eye_text(text: str, hand_eye: HandEye, stamp: str | None = None) -> str:
    """
    Return ``text`` (a robot YAML) with its ``hand_eye`` block set to ``hand_eye``.

    Parameters
    ----------
    text : the file's contents.
    hand_eye : the values to write.
    stamp : the comment put above ``translation_m`` (without the ``#``), or None for none.

    Raises
    ------
    ConfigError : the file has no ``hand_eye:`` key, or more than one.

    """
    lines = text.splitlines()
    heads = [i for i, line in enumerate(lines)
             if _is_content(line) and re.match(r'^\s*hand_eye\s*:', line)]
    if len(heads) != 1:
        raise ConfigError(f'expected one hand_eye: block, found {len(heads)} (add '
                          '"hand_eye:" under ros__parameters)' if not heads else
                          f'expected one hand_eye: block, found {len(heads)}')
    head = heads[0]
    parent = _indent(lines[head])
    value, comment = _split_comment(lines[head].split(':', 1)[1])
    if value:  # a flow mapping on the key's line: rewritten as a block
        lines[head] = ' ' * parent + 'hand_eye:' + comment
        body: list[str] = []
        end = head + 1
    else:
        end = head + 1
        while end < len(lines) and (not lines[end].strip()
                                    or _indent(lines[end]) > parent):
            end += 1
        while end > head + 1 and not lines[end - 1].strip():
            end -= 1  # trailing blank lines belong to what follows
        body = lines[head + 1:end]
    child = next((_indent(line) for line in body if _is_content(line)), parent + 2)
    values = {
        'translation_m': '[' + ', '.join(_number(v, 7) for v in hand_eye.translation_m) + ']',
        'quaternion_xyzw': '[' + ', '.join(_number(v, 9) for v in hand_eye.quaternion_xyzw)
                           + ']',
        'calibrated': 'true' if hand_eye.calibrated else 'false',
    }
    out: list[str] = []
    seen: set[str] = set()
    i = 0
    while i < len(body):
        line = body[i]
        match = re.match(r'^(\s*)([A-Za-z_]+)\s*:(.*)$', line) if _is_content(line) else None
        if _STAMP.match(line):
            i += 1
            continue
        if match and _indent(line) == child and match.group(2) in values:
            key = match.group(2)
            old, comment = _split_comment(match.group(3))
            i += 1
            if old.startswith('[') and ']' not in old:  # a flow list over several lines
                while i < len(body) and ']' not in body[i]:
                    i += 1
                i += 1
            elif not old:  # a block sequence below the key
                while i < len(body) and (not body[i].strip() or _indent(body[i]) > child
                                         or body[i].lstrip().startswith('- ')):
                    i += 1
            if key == 'translation_m' and stamp:
                out.append(' ' * child + '# ' + stamp)
            out.append(f'{" " * child}{key}: {values[key]}{comment}')
            seen.add(key)
            continue
        out.append(line)
        i += 1
    for key in _KEY_ORDER:
        if key not in seen:
            if key == 'translation_m' and stamp:
                out.append(' ' * child + '# ' + stamp)
            out.append(f'{" " * child}{key}: {values[key]}')
    result = lines[:head + 1] + out + lines[end:]
    return '\n'.join(result) + ('\n' if text.endswith('\n') or not text else '')


def _same(a: HandEye, b: HandEye) -> bool:
    q_a, q_b = np.asarray(a.quaternion_xyzw), np.asarray(b.quaternion_xyzw)
    return (np.allclose(a.translation_m, b.translation_m, atol=1e-9, rtol=0)
            and min(np.abs(q_a - q_b).max(), np.abs(q_a + q_b).max()) < 1e-9
            and a.calibrated == b.calibrated)


def write_hand_eye(path: str | Path, hand_eye: HandEye, stamp: str | None = None) -> HandEye:
    """
    Write ``hand_eye`` into the robot YAML at ``path`` in place.

    The file must load with :func:`~moransac_core.robot.config.load_robot_config` before;
    after the write it is read back the same way and must hold ``hand_eye`` (to the written
    precision), else the original text is restored and ConfigError raised.

    Parameters
    ----------
    path : e.g. ``config/robot.yaml``.
    hand_eye : the values to write (see :func:`hand_eye_from_matrix`).
    stamp : the comment line, e.g. ``'calibrated 2026-12-18 ... by moransac calibrate'``.

    Returns
    -------
    The hand-eye as read back from the file.

    """
    path = Path(path)
    load_robot_config(path)
    original = path.read_text()
    text = update_hand_eye_text(original, hand_eye, stamp)
    tmp = path.with_name(f'.{path.name}.{os.getpid()}.tmp')
    try:
        tmp.write_text(text)
        os.chmod(tmp, path.stat().st_mode & 0o7777)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    try:
        written = load_robot_config(path).hand_eye
    except ConfigError as error:
        path.write_text(original)
        raise ConfigError(f'{path}: the updated file did not load ({error}); it was left '
                          'unchanged') from error
    if not _same(written, hand_eye):
        path.write_text(original)
        raise ConfigError(f'{path}: the updated file reads back {written}, not {hand_eye}; it '
                          'was left unchanged')
    return written
