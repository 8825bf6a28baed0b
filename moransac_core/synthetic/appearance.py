"""Random colours and procedural textures for objects and surroundings."""

from __future__ import annotations

import colorsys
from typing import cast

import numpy as np

from moransac_core.synthetic.objects import Texture

__all__ = ['Colour', 'plain_surface', 'random_colour', 'random_texture', 'table_appearance']

Colour = tuple[float, float, float]


def random_colour(rng: np.random.Generator) -> Colour:
    """Return a product-like albedo: any hue, moderate to strong saturation, mid brightness."""
    hue = rng.uniform(0.0, 1.0)
    saturation = rng.uniform(0.15, 0.9)
    value = rng.uniform(0.3, 0.95)
    r, g, b = colorsys.hsv_to_rgb(hue, saturation, value)
    return float(r), float(g), float(b)


def _unit(v: np.ndarray) -> tuple[float, float, float]:
    v = v / np.linalg.norm(v)
    return float(v[0]), float(v[1]), float(v[2])


def random_texture(rng: np.random.Generator, kind: str, height_m: float) -> Texture:
    """Return a random texture fitting an object ``kind`` (cans often get a label band)."""
    colour2 = random_colour(rng)
    if kind in ('cylinder', 'mug') and rng.uniform() < 0.6:
        width = rng.uniform(0.3, 0.7) * height_m
        return Texture(
            'band', colour2, rng.uniform(0.5, 1.0), 1.0 / width, (0.0, 0.0, 1.0),
            rng.uniform(0.35, 0.65) * height_m,
        )
    pattern = rng.choice(['plain', 'stripes', 'blotches'], p=[0.45, 0.25, 0.3])
    if pattern == 'plain':
        return Texture('plain', colour2, 0.0)
    return Texture(
        str(pattern), colour2, rng.uniform(0.2, 0.7), rng.uniform(8.0, 60.0),
        _unit(rng.normal(size=3)),
    )


def table_appearance(rng: np.random.Generator) -> tuple[Colour, Texture]:
    """Return a wood-grain, laminate-grey or white table top."""
    style = rng.choice(['wood', 'grey', 'white'])
    if style == 'wood':
        base = np.array([0.55, 0.36, 0.2]) * rng.uniform(0.7, 1.2)
        grain = cast(Colour, tuple(float(c) for c in np.clip(base * 0.7, 0, 1)))
        texture = Texture('stripes', grain, rng.uniform(0.2, 0.5), rng.uniform(15, 50),
                          _unit(np.array([1.0, rng.normal(0, 0.1), 0.0])))
        return cast(Colour, tuple(float(c) for c in np.clip(base, 0, 1))), texture
    level = rng.uniform(0.45, 0.65) if style == 'grey' else rng.uniform(0.75, 0.9)
    tint = rng.uniform(-0.03, 0.03, size=3)
    colour = cast(Colour, tuple(float(c) for c in np.clip(level + tint, 0, 1)))
    grey = cast(Colour, tuple(float(c) for c in np.clip(np.array(colour) * 0.85, 0, 1)))
    texture = Texture('blotches', grey, 0.3, rng.uniform(5, 15), _unit(rng.normal(size=3)))
    return colour, texture


def plain_surface(rng: np.random.Generator, lo: float, hi: float) -> tuple[Colour, Texture]:
    """Return a nearly grey colour of brightness in [lo, hi] with faint blotches (floor, wall)."""
    level = rng.uniform(lo, hi)
    colour = cast(Colour, tuple(float(c) for c in np.clip(level + rng.uniform(-0.05, 0.05, size=3),
                                                          0, 1)))
    return colour, Texture('blotches', cast(Colour, tuple(float(c) * 0.9 for c in colour)), 0.3,
                           3.0, _unit(rng.normal(size=3)))
