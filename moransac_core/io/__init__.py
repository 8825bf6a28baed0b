"""Reading and writing frames (RGB-D + intrinsics + optional ground truth) and datasets."""

from moransac_core.io.datasets import (
    detect_layout,
    iter_frame_paths,
    iter_frames,
    load_ocid_frame,
    load_osd_frame,
    load_png_pair,
    read_label_png,
    save_label_png,
)
from moransac_core.io.frames import Frame, load_frame, save_frame, validate_frame

__all__ = [
    'Frame',
    'detect_layout',
    'iter_frame_paths',
    'iter_frames',
    'load_frame',
    'load_ocid_frame',
    'load_osd_frame',
    'load_png_pair',
    'read_label_png',
    'save_frame',
    'save_label_png',
    'validate_frame',
]
