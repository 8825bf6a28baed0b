"""Reading and writing frames (RGB-D + intrinsics + optional ground truth) and datasets."""

from moransac_core.io.frames import Frame, load_frame, save_frame, validate_frame

__all__ = ['Frame', 'load_frame', 'save_frame', 'validate_frame']
