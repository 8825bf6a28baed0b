"""
The axial depth noise of a stereo depth camera, σ(z), for thresholds that grow with depth.

A stereo camera measures disparity; a disparity error of ``e`` pixels becomes a depth error
of ``z² e / (f b)`` (focal length ``f`` in pixels, baseline ``b``). Intel gives the RMS error
of the D400 series as ``z² · subpixel / (f · b)`` with a sub-pixel accuracy of about 0.08
(D435: b = 50 mm, f ≈ 615 px at 640 x 480), which is 0.0026 z² m: 1.3 mm at 0.7 m, 2.6 mm at
1 m, 5.9 mm at 1.5 m. A floor keeps the near range from claiming sub-millimetre accuracy (the
quantisation and the correlated share of the noise do not shrink with z).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from moransac_core.config_checks import fail, is_number

__all__ = ['DepthNoise']


@dataclass(frozen=True)
class DepthNoise:
    """
    ``σ(z) = max(floor_m, quadratic_per_m * z²)`` (metres).

    Attributes
    ----------
    floor_m : The smallest σ, whatever the depth.
    quadratic_per_m : σ / z², metres per square metre (0.0026: a D435 at 640 x 480).

    """

    floor_m: float = 0.001
    quadratic_per_m: float = 0.0026

    def __post_init__(self) -> None:
        for name in ('floor_m', 'quadratic_per_m'):
            if not (is_number(getattr(self, name)) and getattr(self, name) > 0):
                fail(self, name, 'a finite number > 0')

    def sigma_m(self, depth_m: np.ndarray | float) -> np.ndarray:
        """σ (metres) at depth ``depth_m`` (metres, any shape)."""
        z = np.asarray(depth_m, dtype=np.float64)
        return np.maximum(self.floor_m, self.quadratic_per_m * z * z)
