"""Depth refinement: a relative-depth model's disparity, scaled to the sensor by RANSAC.

A relative depth model (Depth Anything V2) predicts disparity up to an unknown scale and
shift. Sensor disparity 1 / z on valid pixels is fitted as `scale * predicted + shift` by
RANSAC (two-point line hypotheses, then a least-squares refit on the inliers), and the
refined depth is 1 / (scale * predicted + shift), invalid (0) where that is not positive.

Refiners share one interface: `refiner(rgb, sensor_depth) -> RefinedDepth`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np


@dataclass
class RansacFit:
    scale: float
    shift: float
    inliers: np.ndarray  # bool, same shape as the inputs


@dataclass
class RefinedDepth:
    """depth (H, W) float32 metres, 0 = invalid; scale/shift of the disparity fit (None for
    the sensor depth itself); inliers (H, W) bool of the fit (None likewise)."""

    depth: np.ndarray
    scale: float | None = None
    shift: float | None = None
    inliers: np.ndarray | None = None


def _least_squares(p: np.ndarray, s: np.ndarray) -> tuple[float, float]:
    A = np.stack([p, np.ones_like(p)], -1)
    (a, b), *_ = np.linalg.lstsq(A, s, rcond=None)
    return float(a), float(b)


def ransac_disparity_fit(predicted_disparity: np.ndarray, sensor_disparity: np.ndarray,
                         mask: np.ndarray | None = None, iterations: int = 500,
                         threshold: float | None = None, seed: int = 0,
                         max_score_points: int = 20000, positive_scale: bool = True
                         ) -> tuple[float, float, np.ndarray]:
    """Robust fit sensor ≈ scale * predicted + shift on the pixels of `mask`.

    Hypotheses come from random point pairs (seeded); each is scored by its inlier count
    (|residual| < threshold) on at most `max_score_points` of the masked pixels, the best is
    refitted by least squares on all its inliers, and inliers are recomputed (twice).
    `threshold` is in sensor-disparity units (1/m); None takes 2% of the median sensor
    disparity. With `positive_scale`, hypotheses with scale <= 0 are rejected (a disparity
    model predicts larger values nearer).
    Returns (scale, shift, inlier_mask) with inlier_mask shaped like the inputs.
    """
    pred = np.asarray(predicted_disparity, dtype=np.float64)
    sens = np.asarray(sensor_disparity, dtype=np.float64)
    if pred.shape != sens.shape:
        raise ValueError(f"ransac_disparity_fit: shapes differ: {pred.shape} vs {sens.shape}")
    use = np.isfinite(pred) & np.isfinite(sens)
    if mask is not None:
        use &= np.asarray(mask, dtype=bool)
    index = np.flatnonzero(use)
    if index.size < 2:
        raise ValueError(f"ransac_disparity_fit: need at least 2 valid pixels, got {index.size}")
    p, s = pred.ravel()[index], sens.ravel()[index]
    if threshold is None:
        threshold = 0.02 * float(np.median(np.abs(s)))
    rng = np.random.default_rng(seed)
    score = index.size > max_score_points
    sub = rng.choice(index.size, max_score_points, replace=False) if score else slice(None)
    ps, ss = p[sub], s[sub]

    i = rng.integers(0, p.size, size=(iterations, 2))
    dp = p[i[:, 1]] - p[i[:, 0]]
    good = np.abs(dp) > 1e-12
    a = np.where(good, (s[i[:, 1]] - s[i[:, 0]]) / np.where(good, dp, 1.0), 0.0)
    b = s[i[:, 0]] - a * p[i[:, 0]]
    if positive_scale:
        good &= a > 0
    if not good.any():
        raise ValueError("ransac_disparity_fit: no non-degenerate hypothesis (constant input?)")
    counts = np.zeros(iterations, dtype=np.int64)
    for start in range(0, iterations, 64):  # (64, n) residual blocks bound the memory
        sl = slice(start, start + 64)
        r = np.abs(ss[None, :] - (a[sl, None] * ps[None, :] + b[sl, None]))
        counts[sl] = (r < threshold).sum(1)
    counts[~good] = -1
    best = int(np.argmax(counts))
    scale, shift = float(a[best]), float(b[best])
    inl = np.abs(s - (scale * p + shift)) < threshold
    for _ in range(2):
        if inl.sum() < 2:
            break
        scale, shift = _least_squares(p[inl], s[inl])
        inl = np.abs(s - (scale * p + shift)) < threshold
    inliers = np.zeros(pred.size, dtype=bool)
    inliers[index[inl]] = True
    return scale, shift, inliers.reshape(pred.shape)


def refine_depth(sensor_depth: np.ndarray, relative_disparity: np.ndarray,
                 mask: np.ndarray | None = None, iterations: int = 500,
                 threshold: float | None = None, seed: int = 0) -> RefinedDepth:
    """Scale a relative disparity map to the sensor (RANSAC on valid sensor pixels) and
    return depth = 1 / (scale * d + shift), 0 where that disparity is not positive."""
    sensor_depth = np.asarray(sensor_depth, dtype=np.float64)
    d = np.asarray(relative_disparity, dtype=np.float64)
    if d.shape != sensor_depth.shape:
        raise ValueError(f"refine_depth: relative disparity {d.shape} and sensor depth "
                         f"{sensor_depth.shape} differ in size")
    valid = np.isfinite(sensor_depth) & (sensor_depth > 0)
    if mask is not None:
        valid &= np.asarray(mask, dtype=bool)
    sensor_disp = np.where(valid, 1.0 / np.where(valid, sensor_depth, 1.0), np.nan)
    scale, shift, inliers = ransac_disparity_fit(d, sensor_disp, valid, iterations, threshold,
                                                 seed)
    disp = scale * d + shift
    ok = np.isfinite(disp) & (disp > 0)
    depth = np.where(ok, 1.0 / np.where(ok, disp, 1.0), 0.0).astype(np.float32)
    return RefinedDepth(depth, scale, shift, inliers)


class DepthRefiner(Protocol):
    """rgb (H, W, 3) uint8 and sensor depth (H, W) metres in the same (colour) frame ->
    RefinedDepth."""

    def __call__(self, rgb: np.ndarray, sensor_depth: np.ndarray) -> RefinedDepth: ...


class NoRefiner:
    """`depth_refiner=none`: the sensor depth as it is."""

    def __call__(self, rgb: np.ndarray, sensor_depth: np.ndarray) -> RefinedDepth:
        return RefinedDepth(np.asarray(sensor_depth, dtype=np.float32).copy())


class RelativeDepthRefiner:
    """Any relative-disparity predictor `rgb (H, W, 3) uint8 -> disparity (H, W)`, scaled to
    the sensor by `refine_depth`."""

    def __init__(self, predict: Callable[[np.ndarray], np.ndarray], iterations: int = 500,
                 threshold: float | None = None, seed: int = 0) -> None:
        self.predict = predict
        self.iterations, self.threshold, self.seed = iterations, threshold, seed

    def __call__(self, rgb: np.ndarray, sensor_depth: np.ndarray) -> RefinedDepth:
        disparity = np.asarray(self.predict(rgb), dtype=np.float64)
        if disparity.shape != np.shape(sensor_depth):
            raise ValueError(f"relative depth model returned {disparity.shape}, expected "
                             f"{np.shape(sensor_depth)}")
        return refine_depth(sensor_depth, disparity, iterations=self.iterations,
                            threshold=self.threshold, seed=self.seed)


class DepthAnythingV2Refiner(RelativeDepthRefiner):
    """Depth Anything V2 (`vitacman.capture.depth_anything`) from the authors' released file (a
    state dict of the Depth-Anything-V2 repository's layout, e.g. depth_anything_v2_vitl.pth),
    scaled to the sensor. The file, the `transformers` library and the file's layout are
    checked when the refiner is made, before any capture is read."""

    def __init__(self, checkpoint: str | Path, device: str = "cpu", layout=None,
                 input_size: int = 518, **fit) -> None:
        """layout: a `depth_anything.Layout` (None: the release's, vitl)."""
        import importlib.util

        from vitacman.capture.depth_anything import DepthAnythingV2, Layout

        self.checkpoint = Path(checkpoint)
        self.layout = layout or Layout.of("vitl")
        if not self.checkpoint.is_file():
            raise FileNotFoundError(f"{self.checkpoint}: Depth Anything V2 checkpoint not found "
                                    "(the released .pth, e.g. depth_anything_v2_vitl.pth)")
        if importlib.util.find_spec("transformers") is None:
            raise ValueError("the Depth Anything V2 refiner needs the `transformers` library "
                             "(make setup installs it); or use depth_refiner=none")
        self.model = DepthAnythingV2.from_file(self.checkpoint, self.layout, input_size, device)
        super().__init__(self.model, **fit)


def make_refiner(name: str | None, checkpoint: str | Path | None = None, device: str = "cpu",
                 model: Mapping | None = None, **fit) -> DepthRefiner:
    """`none` | `depth_anything_v2` (needs `checkpoint`, the released .pth; `model`: its
    encoder, features, out_channels and input_size)."""
    if name in ("none", None):
        return NoRefiner()
    if name == "depth_anything_v2":
        if checkpoint is None:
            raise ValueError("depth_refiner=depth_anything_v2 needs a local checkpoint path")
        from vitacman.capture.depth_anything import Layout

        model = dict(model or {})
        input_size = model.pop("input_size", 518)
        layout = Layout.of(**model) if model else None
        return DepthAnythingV2Refiner(checkpoint, device, layout, input_size, **fit)
    raise ValueError(f"unknown depth refiner {name!r} (expected 'none' or 'depth_anything_v2')")
