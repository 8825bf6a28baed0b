"""Oriented-box overlap by the separating-axis theorem, candidate boxes against a batch."""

from __future__ import annotations

from typing import cast

import numpy as np

__all__ = ['BOX_CORNER_SIGNS', 'obb_corners', 'obb_overlaps']

# the nine edge-edge axes a_i x b_j, with the index pairs the test needs
_I = np.repeat(np.arange(3), 3)
_J = np.tile(np.arange(3), 3)
_I1, _I2 = (_I + 1) % 3, (_I + 2) % 3
_J1, _J2 = (_J + 1) % 3, (_J + 2) % 3
BOX_CORNER_SIGNS = np.array(
    [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
"""(8, 3) corner signs of a box; corners are ``centre + (signs * half) @ axes.T``."""


def obb_overlaps(
    centre: np.ndarray,
    axes: np.ndarray,
    half: np.ndarray,
    centres: np.ndarray,
    axes_batch: np.ndarray,
    halves: np.ndarray,
) -> np.ndarray:
    """
    Test boxes of one shape at one or K positions against M others (Ericson, RTCD 4.4).

    A box is its centre, axes (3, 3) with the box axes as columns, and half extents (3,).
    ``centre`` is (3,) or (K, 3) (the same box translated); the batch is ``centres`` (M, 3),
    ``axes_batch`` (M, 3, 3), ``halves`` (M, 3). Returns (M,) or (K, M) bool; boxes that
    only touch count as overlapping. Grow or shrink ``half`` to demand clearance or allow
    contact.
    """
    centre = np.asarray(centre, float)
    single = centre.ndim == 1
    centre = centre.reshape(-1, 3)
    if len(centres) == 0:
        result = np.zeros((len(centre), 0), bool)
        return result[0] if single else result
    a, b = np.asarray(half, float), halves
    R = np.einsum('ki,mkj->mij', axes, axes_batch)  # (M, 3, 3): a_i . b_j
    absR = np.abs(R) + 1e-9
    t = (centres[None] - centre[:, None]) @ axes  # (K, M, 3): offsets in A's frame
    separated = np.any(np.abs(t) > a + np.einsum('mij,mj->mi', absR, b), axis=2)
    t_b = np.einsum('kmi,mij->kmj', t, R)
    separated |= np.any(np.abs(t_b) > absR.transpose(0, 2, 1) @ a + b, axis=2)
    ra = a[_I1] * absR[:, _I2, _J] + a[_I2] * absR[:, _I1, _J]  # (M, 9)
    rb = b[:, _J1] * absR[:, _I, _J2] + b[:, _J2] * absR[:, _I, _J1]
    lhs = np.abs(t[..., _I2] * R[:, _I1, _J] - t[..., _I1] * R[:, _I2, _J])  # (K, M, 9)
    separated |= np.any(lhs > ra + rb, axis=2)
    return cast('np.ndarray', ~separated[0] if single else ~separated)


def obb_corners(centre: np.ndarray, axes: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Return the 8 corners (8, 3) of an oriented box."""
    return cast('np.ndarray', centre + (BOX_CORNER_SIGNS * half) @ axes.T)
