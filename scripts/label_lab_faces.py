#!/usr/bin/env python3
"""
Turn the hand-drawn lab faces (data/lab_faces/faces.json) into plane labels, and labelled frames.

The lab frames have no ground truth. A person draws, per frame, a rough polygon (or several)
over each face to score: a box side, a lid, the table top, the floor. Drawn roughly on purpose:
each face's label is then the points inside its polygons that lie on the plane fitted to them
(RANSAC, then least squares on the inliers, the band growing with depth as a depth camera's
noise does: max(4 mm, 3 x 1.5e-3 z^2), or a face's own ``band_mm`` where the depth of a large
surface bends more than that), in connected pieces of at least 5 % of the face; objects
standing on a table inside its polygon fall out, so do pixels past a face's edge. Everything
not on a labelled face is ignored (-1): scores on these frames say whether each labelled face
is one cluster and no cluster spans two of them, not how the rest of the frame is cut.

    python3 scripts/label_lab_faces.py                        # data/lab_faces/plane_labels/
    python3 scripts/label_lab_faces.py --frames /tmp/lab_faces  # also labelled .npz frames
    moransac eval --frames /tmp/lab_faces --methods mo-ransac,fps-postprocess,o3d-patches
    python3 scripts/label_lab_faces.py --overlay /tmp/lab_faces_overlays  # to check the labels
    python3 scripts/label_lab_faces.py --score mo-ransac,fps-postprocess,o3d-patches

faces.json: ``{"frames": {"0000": [{"name": "...", "polygons": [[[u, v], ...], ...]}, ...]}}``
(pixel coordinates, u right, v down), with optional ``exclude`` polygons (an object whose
inside lies within the band, a bowl's bottom) and ``band_mm``; face k of a frame gets label
k + 1.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw
from scipy import ndimage

from moransac_core.geometry.cloud import backproject, valid_depth_mask
from moransac_core.io.datasets import iter_frames, save_label_png
from moransac_core.io.frames import Frame, save_frame

ROOT = Path(__file__).resolve().parents[1]
LAB = ROOT / 'data' / 'lab_tabletop'
FACES = ROOT / 'data' / 'lab_faces' / 'faces.json'
_RANSAC_ROUNDS = 300
_MIN_PIECE = 0.05


def _band_m(z: np.ndarray, band_mm: float | None = None) -> np.ndarray:
    if band_mm is not None:
        return np.full(z.shape, band_mm * 1e-3)
    return np.maximum(0.004, 3 * 1.5e-3 * z**2)


def _mask(polygons: list[list[list[float]]], shape: tuple[int, int]) -> np.ndarray:
    image = Image.new('1', (shape[1], shape[0]), 0)
    draw = ImageDraw.Draw(image)
    for polygon in polygons:
        draw.polygon([tuple(p) for p in polygon], fill=1)
    return np.asarray(image, dtype=bool)


def _plane_inliers(xyz: np.ndarray, rng: np.random.Generator,
                   band_mm: float | None = None) -> np.ndarray:
    """Return the inlier mask of the dominant plane of ``xyz`` (N, 3)."""
    band = _band_m(xyz[:, 2], band_mm)
    best = np.zeros(len(xyz), bool)
    for _ in range(_RANSAC_ROUNDS):
        a, b, c = xyz[rng.choice(len(xyz), 3, replace=False)]
        normal = np.cross(b - a, c - a)
        norm = np.linalg.norm(normal)
        if norm < 1e-9:
            continue
        normal /= norm
        inliers = np.abs((xyz - a) @ normal) <= band
        if inliers.sum() > best.sum():
            best = inliers
    for _ in range(2):  # least squares on the inliers, then the band again
        centre = xyz[best].mean(axis=0)
        normal = np.linalg.svd(xyz[best] - centre, full_matrices=False)[2][2]
        best = np.abs((xyz - centre) @ normal) <= band
    return best


def label_frame(frame: Frame, faces: list[dict], seed: int = 0) -> np.ndarray:
    """Return the (H, W) int32 labels of ``faces`` on ``frame``: k + 1 on face k, -1 elsewhere."""
    rng = np.random.default_rng(seed)
    shape = frame.depth_m.shape
    labels = np.full(shape, -1, np.int32)
    valid = valid_depth_mask(frame.depth_m)
    for k, face in enumerate(faces):
        inside = _mask(face['polygons'], shape) & valid & (labels < 0)
        if face.get('exclude'):
            inside &= ~_mask(face['exclude'], shape)
        pixels = np.flatnonzero(inside.reshape(-1))
        if len(pixels) < 50:
            raise ValueError(f'{frame.name}: face {face["name"]!r} has {len(pixels)} valid pixels')
        xyz = backproject(frame.depth_m, frame.K, pixels)
        on = np.zeros(shape, bool)
        on.reshape(-1)[pixels[_plane_inliers(xyz, rng, face.get('band_mm'))]] = True
        pieces, count = ndimage.label(on)
        sizes = np.bincount(pieces.reshape(-1), minlength=count + 1)[1:]
        keep = np.flatnonzero(sizes >= _MIN_PIECE * sizes.sum()) + 1
        labels[np.isin(pieces, keep)] = k + 1
    return labels


def _overlay(frame: Frame, labels: np.ndarray, path: Path) -> None:
    colours = np.random.default_rng(3).integers(60, 256, (labels.max() + 2, 3))
    out = frame.rgb.astype(np.float64) * 0.45
    shown = labels > 0
    out[shown] = 0.35 * frame.rgb[shown] + 0.65 * colours[labels[shown]]
    Image.fromarray(out.astype(np.uint8)).save(path)


def face_scores(pred: np.ndarray, labels: np.ndarray) -> list[tuple[float, int]]:
    """
    Return, per labelled face, the IoU of its best cluster and how many clusters cover it.

    Over the labelled pixels only (the rest is ignored, as ``moransac eval`` ignores -1): a
    cluster's pixels on unlabelled ground do not count against it. "Covering" clusters hold
    at least 5 % of the face.
    """
    on = labels > 0
    out = []
    for k in range(1, int(labels.max()) + 1):
        face = labels == k
        clusters, counts = np.unique(pred[face], return_counts=True)
        best = int(np.argmax(counts))
        cluster = (pred == clusters[best]) & on
        iou = counts[best] / (face.sum() + cluster.sum() - counts[best])
        out.append((float(iou), int((counts >= 0.05 * face.sum()).sum())))
    return out


def _score(frames: dict[str, Frame], faces: dict[str, list[dict]], methods: list[str]) -> None:
    from moransac_core.inference.frame import segment_frame
    from moransac_core.inference.methods import make_segmenter

    rows, found = [], dict.fromkeys(methods, 0)
    total = sum(len(faces[name]) for name in frames)
    for method in methods:
        segmenter = make_segmenter(method)
        for name, frame in sorted(frames.items()):
            pred = segment_frame(frame, segmenter).labels
            for face, (iou, pieces) in zip(faces[name], face_scores(pred, frame.labels),
                                           strict=True):
                rows.append(f'| {name} | {face["name"]} | {method} | {iou:.3f} | {pieces} |')
                found[method] += iou >= 0.75
    print('| frame | face | method | best IoU | clusters >= 5 % |\n|---|---|---|---:|---:|')
    print('\n'.join(sorted(rows)))
    print('\nfound whole (IoU >= 0.75): ' + ', '.join(
        f'{method} {found[method]} of {total}' for method in methods))


def main(argv: list[str] | None = None) -> int:
    """Write the label PNGs (and, when asked, labelled frames and overlays)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--faces', type=Path, default=FACES)
    parser.add_argument('--labels', type=Path, default=FACES.parent / 'plane_labels',
                        help='where the label PNGs go (default: %(default)s)')
    parser.add_argument('--frames', type=Path, default=None,
                        help='also write labelled .npz frames here, for moransac eval')
    parser.add_argument('--overlay', type=Path, default=None,
                        help='also write each frame with its labelled faces drawn')
    parser.add_argument('--score', default=None, metavar='METHODS',
                        help="comma-separated methods: print each face's best-cluster IoU")
    args = parser.parse_args(argv)
    faces = json.loads(args.faces.read_text())['frames']
    frames = {name: frame for name, frame in iter_frames(LAB) if name in faces}
    for path in (args.labels, args.frames, args.overlay):
        if path is not None:
            path.mkdir(parents=True, exist_ok=True)
    for name, frame in sorted(frames.items()):
        if not isinstance(frame, Frame):
            print(f'{name}: {frame}', file=sys.stderr)
            return 1
        labels = label_frame(frame, faces[name])
        save_label_png(args.labels / f'{name}.png', labels)
        sizes = [int((labels == k + 1).sum()) for k in range(len(faces[name]))]
        print(f'{name}: ' + ', '.join(f'{face["name"]} {size} px'
                                      for face, size in zip(faces[name], sizes, strict=True)))
        frame.labels = labels
        if args.frames is not None:
            save_frame(args.frames / f'{name}.npz', frame)
        if args.overlay is not None:
            _overlay(frame, labels, args.overlay / f'{name}.png')
    if args.score:
        _score({n: f for n, f in frames.items() if isinstance(f, Frame)}, faces,
               args.score.split(','))
    return 0


if __name__ == '__main__':
    sys.exit(main())
