"""Square crops around movable parts: where the handle detector of the two-stage (cascade)
detector looks, in training (around jittered ground-truth parts) and at inference (around the
detected ones).

Boxes and windows are xyxy pixels of the full image (x right, y down, continuous
coordinates). A part's window is the square centred on its box with side
`max(w, h) * (1 + 2 * margin)`; it may reach outside the image, where the crop is black.
A crop is the window resized to (size, size) pixels; `to_crop` / `from_crop` map boxes
between the two frames.
"""

from __future__ import annotations

import cv2
import numpy as np


def crop_windows(boxes_xyxy: np.ndarray, margin: float, shift: float = 0.0,
                 scale: float = 0.0, rng: np.random.Generator | None = None) -> np.ndarray:
    """(N, 4) square windows (xyxy) of N part boxes (N, 4). With `rng`, each window's centre
    moves by a uniform fraction in +-`shift` of its side per axis and its side is multiplied
    by exp(uniform +-`scale`): the looseness of detected boxes, for training."""
    boxes = np.asarray(boxes_xyxy, np.float64).reshape(-1, 4)
    centre = (boxes[:, :2] + boxes[:, 2:]) / 2
    side = (boxes[:, 2:] - boxes[:, :2]).max(1) * (1 + 2 * float(margin))
    if rng is not None:
        n = len(boxes)
        side = side * np.exp(rng.uniform(-scale, scale, n))
        centre = centre + rng.uniform(-shift, shift, (n, 2)) * side[:, None]
    side = np.maximum(side, 1.0)
    return np.concatenate([centre - side[:, None] / 2, centre + side[:, None] / 2], 1)


def crop_image(rgb: np.ndarray, window_xyxy: np.ndarray, size: int) -> np.ndarray:
    """(size, size, 3) uint8: the square window of an (H, W, 3) image, resampled (area
    averaging when it shrinks), black outside the image."""
    x0, y0, x1, _ = (float(v) for v in window_xyxy)
    f = size / (x1 - x0)
    if f < 1:  # shrink the image first (by exactly f) so the warp below does not alias
        rgb = cv2.resize(rgb, None, fx=f, fy=f, interpolation=cv2.INTER_AREA)
        x0, y0, f = x0 * f, y0 * f, 1.0
    # the warp maps pixel centres (index i at continuous i + 0.5): crop index
    # j = f * (i + 0.5 - x0) - 0.5
    affine = np.array([[f, 0, (0.5 - x0) * f - 0.5], [0, f, (0.5 - y0) * f - 0.5]], np.float64)
    return cv2.warpAffine(np.ascontiguousarray(rgb), affine, (size, size),
                          flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def to_crop(boxes_xyxy: np.ndarray, window_xyxy: np.ndarray, size: int) -> np.ndarray:
    """(N, 4) boxes of the full image in the crop's pixels of one window (not clipped)."""
    window = np.asarray(window_xyxy, np.float64)
    f = size / (window[2] - window[0])
    return (np.asarray(boxes_xyxy, np.float64).reshape(-1, 4) - np.tile(window[:2], 2)) * f


def from_crop(boxes_xyxy: np.ndarray, window_xyxy: np.ndarray, size: int) -> np.ndarray:
    """(N, 4) boxes in a crop's pixels back in the full image's pixels (`to_crop`'s inverse)."""
    window = np.asarray(window_xyxy, np.float64)
    f = (window[2] - window[0]) / size
    return np.asarray(boxes_xyxy, np.float64).reshape(-1, 4) * f + np.tile(window[:2], 2)
