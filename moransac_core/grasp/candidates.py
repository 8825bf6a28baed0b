"""
Suction grasp candidates as one struct of arrays, with vectorised transform, sort and save.

A candidate is a contact point on a surface and an approach direction into it (the suction
cup's axis, the tool's z axis), with the cluster it lies on and a score (higher is better).
"""

from __future__ import annotations

import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from moransac_core.errors import MoransacError

__all__ = ['CandidateFileError', 'GraspCandidates']


class CandidateFileError(MoransacError):
    """A grasp candidate file that cannot be read."""


@dataclass(frozen=True)
class GraspCandidates:
    """
    K suction candidates in one frame (camera frame unless transformed).

    Attributes
    ----------
    score : (K,) float64, higher is better.
    point : (K, 3) float64 contact points, metres.
    approach : (K, 3) float64 unit approach directions, into the surface.
    cluster : (K,) int64 label of the cluster each candidate lies on.

    """

    score: np.ndarray
    point: np.ndarray
    approach: np.ndarray
    cluster: np.ndarray

    def __post_init__(self) -> None:
        k = np.shape(self.score)[0] if np.ndim(self.score) == 1 else -1
        shapes = {'score': (k,), 'point': (k, 3), 'approach': (k, 3), 'cluster': (k,)}
        for name, shape in shapes.items():
            if k < 0 or np.shape(getattr(self, name)) != shape:
                raise ValueError(f'candidate {name} must have shape {shape}, got '
                                 f'{np.shape(getattr(self, name))}')

    @classmethod
    def empty(cls) -> GraspCandidates:
        return cls(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.int64))

    @classmethod
    def concatenate(cls, parts: list[GraspCandidates]) -> GraspCandidates:
        if not parts:
            return cls.empty()
        return cls(*(np.concatenate([getattr(p, name) for p in parts])
                     for name in ('score', 'point', 'approach', 'cluster')))

    def __len__(self) -> int:
        return int(self.score.shape[0])

    @property
    def normal(self) -> np.ndarray:
        """(K, 3) unit surface normals: minus the approach, towards the camera."""
        return -self.approach

    def take(self, index: np.ndarray | slice) -> GraspCandidates:
        """Return the candidates at ``index`` (an index array, boolean mask or slice)."""
        return GraspCandidates(self.score[index], self.point[index], self.approach[index],
                               self.cluster[index])

    def sort_by_score(self) -> GraspCandidates:
        """Best first; ties keep their order."""
        return self.take(np.argsort(-self.score, kind='stable'))

    def transform(self, T: np.ndarray) -> GraspCandidates:
        """Apply the (4, 4) rigid transform ``T`` (e.g. ``T_base_cam``) to points and axes."""
        T = np.asarray(T, np.float64)
        if T.shape != (4, 4):
            raise ValueError(f'transform must be (4, 4), got {T.shape}')
        R, t = T[:3, :3], T[:3, 3]
        return GraspCandidates(self.score.copy(), self.point @ R.T + t, self.approach @ R.T,
                               self.cluster.copy())

    def save(self, path: str | Path) -> Path:
        """Write an ``.npz`` with the four arrays."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, score=self.score, point=self.point, approach=self.approach,
                            cluster=self.cluster)
        return path

    @classmethod
    def load(cls, path: str | Path) -> GraspCandidates:
        """Read a file written by :meth:`save`; CandidateFileError names what is wrong."""
        try:
            data = np.load(path, allow_pickle=False)
            if not isinstance(data, np.lib.npyio.NpzFile):  # a bare .npy array
                raise CandidateFileError(f'{path}: not a grasp candidate file (one array, '
                                         'not an .npz archive)')
            with data:
                arrays = {name: np.asarray(data[name]) for name in
                          ('score', 'point', 'approach', 'cluster')}
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile,
                zlib.error) as exc:
            raise CandidateFileError(f'{path}: not a grasp candidate file ({exc})') from exc
        try:
            candidates = cls(arrays['score'].astype(np.float64),
                             arrays['point'].astype(np.float64),
                             arrays['approach'].astype(np.float64),
                             arrays['cluster'].astype(np.int64))
        except ValueError as exc:
            raise CandidateFileError(f'{path}: {exc}') from exc
        finite = all(np.isfinite(getattr(candidates, n)).all() for n in
                     ('score', 'point', 'approach'))
        if not finite:
            raise CandidateFileError(f'{path}: non-finite values')
        return candidates
