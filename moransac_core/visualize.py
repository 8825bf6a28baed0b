"""Pictures of segmentations: label colours, overlays on the colour image, side-by-side panels."""

from __future__ import annotations

from pathlib import Path
from typing import cast

import numpy as np

__all__ = ['draw_pick', 'label_boundaries', 'label_colors', 'overlay', 'save_png',
           'side_by_side']


def label_colors(num_labels: int, seed: int = 7) -> np.ndarray:
    """
    Return (num_labels + 1, 3) uint8 colours; row 0 (unassigned) is black.

    Colours are well separated in hue and stable for a given ``seed``.
    """
    import colorsys

    rng = np.random.default_rng(seed)
    golden = 0.618033988749895
    hues = (rng.random() + golden * np.arange(num_labels)) % 1.0
    colours = [colorsys.hsv_to_rgb(h, 0.75 + 0.25 * (i % 2), 0.95 - 0.25 * (i % 3 == 2))
               for i, h in enumerate(hues)]
    table = np.zeros((num_labels + 1, 3), np.uint8)
    if num_labels:
        table[1:] = (np.asarray(colours) * 255).astype(np.uint8)
    return table


def label_boundaries(labels: np.ndarray) -> np.ndarray:
    """Return the (H, W) mask of pixels whose right or lower neighbour has another label."""
    edge = np.zeros(labels.shape, bool)
    edge[:, :-1] |= labels[:, :-1] != labels[:, 1:]
    edge[:-1, :] |= labels[:-1, :] != labels[1:, :]
    return edge


def overlay(rgb: np.ndarray, labels: np.ndarray, alpha: float = 0.55) -> np.ndarray:
    """Blend label colours over ``rgb`` (H, W, 3) uint8; unassigned pixels are dimmed grey."""
    colours = label_colors(int(labels.max(initial=0)))[np.clip(labels, 0, None)]
    grey = rgb.mean(axis=2, keepdims=True).repeat(3, axis=2) * 0.5
    out = np.where(labels[..., None] > 0,
                   (1 - alpha) * rgb + alpha * colours, grey).astype(np.uint8)
    out[label_boundaries(labels)] = 255
    return cast(np.ndarray, out)


def save_png(path: str | Path, image: np.ndarray) -> Path:
    """Write an (H, W, 3) uint8 image as PNG, creating the folder."""
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image).save(path)
    return path


def side_by_side(images: list[np.ndarray], gap: int = 4) -> np.ndarray:
    """Concatenate equally tall (H, W, 3) images left to right with white gaps."""
    height = images[0].shape[0]
    spacer = np.full((height, gap, 3), 255, np.uint8)
    parts: list[np.ndarray] = []
    for image in images:
        parts += [image, spacer]
    return np.concatenate(parts[:-1], axis=1)


def draw_pick(image: np.ndarray, K: np.ndarray, point: np.ndarray, normal: np.ndarray,
              radius_m: float, colour: tuple[int, int, int], thickness_px: int = 2,
              ) -> np.ndarray:
    """
    Draw a suction pick on ``image`` (H, W, 3) uint8, in place, and return ``image``.

    The pick is drawn as the cup's rim (a circle of ``radius_m`` around camera-frame ``point``
    in the plane of ``normal``, projected through K) and a cross at its centre.
    """
    point, normal = np.asarray(point, np.float64), np.asarray(normal, np.float64)
    normal = normal / np.linalg.norm(normal)
    a = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(normal, a)
    angles = np.linspace(0.0, 2 * np.pi, 180, endpoint=False)
    rim = point + radius_m * (np.outer(np.cos(angles), a) + np.outer(np.sin(angles), b))
    centre_px = (K @ point)[:2] / point[2]
    span = max(4.0, 0.5 * radius_m * K[0, 0] / point[2])
    cross = [centre_px + t * np.array(d) for d in ((1, 0), (0, 1)) for t in
             np.linspace(-span, span, int(4 * span) + 1)]
    pixels = np.concatenate([(rim @ K.T)[:, :2] / rim[:, 2:3], np.array(cross)])
    height, width = image.shape[:2]
    for du in range(-(thickness_px // 2), thickness_px - thickness_px // 2):
        for dv in range(-(thickness_px // 2), thickness_px - thickness_px // 2):
            u = np.round(pixels[:, 0]).astype(int) + du
            v = np.round(pixels[:, 1]).astype(int) + dv
            inside = (u >= 0) & (u < width) & (v >= 0) & (v < height)
            image[v[inside], u[inside]] = colour
    return image
