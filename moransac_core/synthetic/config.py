"""
Configuration of the synthetic tabletop generator: image, camera, sensor model and rendering.

All lengths are metres, angles degrees, probabilities in [0, 1]; the unit is in every name.
Per-scene-kind layout ranges (object counts, sizes, camera distance) live in ``kinds.py``.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from moransac_core.errors import ConfigError

__all__ = ['CONFIG_KINDS', 'SCENE_KINDS', 'SyntheticConfig']

SCENE_KINDS = ('sparse', 'mixed', 'dense', 'rows')
"""The scene kinds ``generate_scene`` can build (see ``kinds.py`` for what each looks like)."""

CONFIG_KINDS = ('series', *SCENE_KINDS)
"""Accepted values of ``SyntheticConfig.kind``; ``'series'`` alternates kinds by frame index."""

_PROBABILITIES = (
    'wall_probability', 'edge_hole_probability', 'flying_pixel_probability',
    'speckle_hole_probability', 'noise_correlated_fraction',
)
_POSITIVE = (
    'fx_px', 'fy_px', 'depth_unit_m', 'depth_min_m', 'depth_max_m', 'noise_base_m',
    'stereo_baseline_m', 'edge_disparity_jump_px', 'noise_correlation_px',
)
_NON_NEGATIVE = (
    'noise_quadratic_per_m', 'noise_reference_depth_m', 'noise_angle_m', 'camera_roll_deg_max',
    'rgb_noise_std', 'albedo_noise_std',
)


@dataclass(frozen=True)
class SyntheticConfig:
    """
    Settings of the synthetic RGB-D tabletop generator (defaults mimic a RealSense D435).

    Attributes
    ----------
    kind : ``'series'`` (even frame index dense clutter, odd index mixed/sparse/rows) or one
        of ``SCENE_KINDS`` for every frame.
    image_width_px, image_height_px : image size.
    fx_px, fy_px, cx_px, cy_px : pinhole intrinsics of the depth-aligned colour camera.
    camera_tilt_deg_min, camera_tilt_deg_max : angle of the optical axis from straight down.
    camera_roll_deg_max : uniform roll jitter about the optical axis, +-.
    wall_probability : chance of a wall behind the table.
    sensor_noise : False gives the exact ray-cast depth (no noise, holes, flying pixels or
        quantization), for ground-truth checks.
    depth_unit_m : depth quantization step (D435 default 1 mm).
    depth_min_m, depth_max_m : valid depth range; outside it depth is 0.
    noise_base_m, noise_quadratic_per_m, noise_reference_depth_m : axial noise
        ``sigma(z) = base + quadratic * max(z - reference, 0) ** 2``.
    noise_angle_m : incidence term ``angle / sqrt(z) * theta^2 / (pi/2 - theta)^2`` added to
        sigma (Nguyen et al. 2012).
    noise_correlated_fraction : share of the noise variance that is spatially correlated.
    noise_correlation_px : correlation length of that share.
    stereo_baseline_m : left-right imager baseline; sets disparity and the stereo shadow.
    stereo_shadow : invalidate pixels the right imager cannot see.
    grazing_hole_start_deg, grazing_hole_full_deg : incidence angles between which the chance
        of a hole rises linearly from 0 to 1.
    edge_disparity_jump_px : second difference of disparity that marks a depth edge.
    edge_hole_probability : chance that a depth-edge pixel becomes a hole.
    flying_pixel_probability : chance that a remaining depth-edge pixel takes a depth between
        its two sides (such pixels get label -1).
    speckle_hole_probability : chance of a hole at any pixel.
    shadows : cast shadows from the key light in the colour image.
    rgb_noise_std : colour sensor noise, fraction of full scale.
    albedo_noise_std : per-pixel multiplicative texture noise.
    curved_mesh_segments : angular resolution of curved meshes.

    """

    kind: str = 'series'
    image_width_px: int = 640
    image_height_px: int = 480
    fx_px: float = 615.0
    fy_px: float = 615.0
    cx_px: float = 320.0
    cy_px: float = 240.0
    camera_tilt_deg_min: float = 20.0
    camera_tilt_deg_max: float = 60.0
    camera_roll_deg_max: float = 5.0
    wall_probability: float = 0.35
    sensor_noise: bool = True
    depth_unit_m: float = 0.001
    depth_min_m: float = 0.17
    depth_max_m: float = 4.0
    noise_base_m: float = 0.001
    noise_quadratic_per_m: float = 0.0019
    noise_reference_depth_m: float = 0.4
    noise_angle_m: float = 0.0001
    noise_correlated_fraction: float = 0.4
    noise_correlation_px: float = 6.0
    stereo_baseline_m: float = 0.05
    stereo_shadow: bool = True
    grazing_hole_start_deg: float = 72.0
    grazing_hole_full_deg: float = 86.0
    edge_disparity_jump_px: float = 0.75
    edge_hole_probability: float = 0.45
    flying_pixel_probability: float = 0.3
    speckle_hole_probability: float = 0.002
    shadows: bool = True
    rgb_noise_std: float = 0.012
    albedo_noise_std: float = 0.03
    curved_mesh_segments: int = 64

    def __post_init__(self) -> None:
        if self.kind not in CONFIG_KINDS:
            raise ConfigError(f'kind must be one of {CONFIG_KINDS}, got {self.kind!r}')
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type in ('float', 'int') and (
                isinstance(value, bool) or not isinstance(value, (int, float))
            ):
                raise ConfigError(f'{f.name} must be a number, got {value!r}')
            if f.type == 'bool' and not isinstance(value, bool):
                raise ConfigError(f'{f.name} must be True or False, got {value!r}')
        for name in ('image_width_px', 'image_height_px', 'curved_mesh_segments'):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 8:
                raise ConfigError(f'{name} must be an integer >= 8, got {getattr(self, name)}')
        for name in _POSITIVE:
            if not getattr(self, name) > 0:
                raise ConfigError(f'{name} must be > 0, got {getattr(self, name)}')
        for name in _NON_NEGATIVE:
            if not getattr(self, name) >= 0:
                raise ConfigError(f'{name} must be >= 0, got {getattr(self, name)}')
        for name in _PROBABILITIES:
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f'{name} must be in [0, 1], got {getattr(self, name)}')
        if not 0.0 <= self.camera_tilt_deg_min <= self.camera_tilt_deg_max < 80.0:
            raise ConfigError(
                'need 0 <= camera_tilt_deg_min <= camera_tilt_deg_max < 80, got '
                f'{self.camera_tilt_deg_min}, {self.camera_tilt_deg_max}'
            )
        if not 0.0 < self.grazing_hole_start_deg < self.grazing_hole_full_deg <= 90.0:
            raise ConfigError(
                'need 0 < grazing_hole_start_deg < grazing_hole_full_deg <= 90, got '
                f'{self.grazing_hole_start_deg}, {self.grazing_hole_full_deg}'
            )
        if self.depth_min_m >= self.depth_max_m:
            raise ConfigError(
                f'depth_min_m ({self.depth_min_m}) must be below depth_max_m ({self.depth_max_m})'
            )
        inside = 0 <= self.cx_px <= self.image_width_px and 0 <= self.cy_px <= self.image_height_px
        if not inside:
            raise ConfigError(
                f'principal point ({self.cx_px}, {self.cy_px}) lies outside the '
                f'{self.image_width_px}x{self.image_height_px} image'
            )
