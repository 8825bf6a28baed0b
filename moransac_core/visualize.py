"""Pictures of segmentations: label colours, overlays on the colour image, side-by-side panels."""

from __future__ import annotations

from pathlib import Path

import numpy as np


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
    return out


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
