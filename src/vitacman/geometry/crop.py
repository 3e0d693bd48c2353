"""The window around a part that a flow net may see instead of the whole scene."""

from __future__ import annotations

import numpy as np


def part_window(points: np.ndarray, part: np.ndarray, margin: float | None) -> np.ndarray:
    """(N,) bool: the points (N, 3) inside the axis-aligned box of the part's points (`part`,
    (N,) bool), in the points' frame, grown on every side by `margin` times the box's diagonal.
    Every point of the part is inside; `margin` None (no window) or a part with no point gives
    the whole cloud."""
    part = np.asarray(part, bool)
    if margin is None or not part.any():
        return np.ones(len(points), bool)
    if margin < 0:
        raise ValueError(f"crop margin must be >= 0, got {margin}")
    low, high = points[part].min(0), points[part].max(0)
    grow = margin * float(np.linalg.norm(high - low))
    return np.all((points >= low - grow) & (points <= high + grow), axis=1)
