"""Random joint states and cameras for rendering, seeded by an explicit generator.

Object frame: z up, the front faces -x (as PartNet-Mobility objects load in SAPIEN). Camera
poses are OpenCV (x right, y down, z forward) camera -> world 4x4 matrices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vitacman.assets import ObjectModel
from vitacman.geometry import closed_limit


@dataclass(frozen=True)
class JointSampling:
    """mode: "closed" (the limit nearer 0), "uniform" over the limits, or "partial" (from
    closed up to `partial_max` of the range)."""

    mode: str = "uniform"
    partial_max: float = 0.5

    def __post_init__(self) -> None:
        if self.mode not in ("closed", "uniform", "partial"):
            raise ValueError(
                f"joint sampling mode must be closed|uniform|partial, got {self.mode!r}")


@dataclass(frozen=True)
class CameraSampling:
    """Views on a sphere around the object: azimuth about z relative to the front (deg),
    elevation above the horizontal (deg), distance in multiples of the bounding-box diagonal,
    look-at point jittered by a Gaussian of `lookat_jitter` metres around the box centre."""

    azimuth_deg: tuple[float, float] = (-60.0, 60.0)
    elevation_deg: tuple[float, float] = (5.0, 45.0)
    distance: tuple[float, float] = (1.1, 1.8)
    lookat_jitter: float = 0.05


def closed_state(model: ObjectModel) -> np.ndarray:
    """(K,) the closed joint state: for each part the limit nearer 0."""
    return closed_limit([p.lower for p in model.movable_parts],
                        [p.upper for p in model.movable_parts])


def sample_joint_state(model: ObjectModel, rng: np.random.Generator,
                       how: JointSampling) -> np.ndarray:
    """(K,) joint positions within the limits of every movable part."""
    lower = np.array([p.lower for p in model.movable_parts], dtype=np.float64)
    upper = np.array([p.upper for p in model.movable_parts], dtype=np.float64)
    closed = closed_state(model)
    if how.mode == "closed":
        return closed
    if how.mode == "uniform":
        return rng.uniform(lower, upper)
    far = np.where(closed == lower, upper, lower)
    return closed + rng.uniform(0.0, how.partial_max, size=len(closed)) * (far - closed)


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """OpenCV camera -> world pose at `eye` looking at `target` with image-up along `up`."""
    z = np.asarray(target, float) - np.asarray(eye, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))  # image right; image down = z x right = -up
    if np.linalg.norm(x) < 1e-9:  # looking straight along up: any image orientation
        x = np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.c_[x, np.cross(z, x), z]
    T[:3, 3] = eye
    return T


def sample_cameras(bounds: np.ndarray, n: int, rng: np.random.Generator,
                   how: CameraSampling) -> np.ndarray:
    """(n, 4, 4) camera poses around an object with world bounds (2, 3)."""
    centre = bounds.mean(0)
    diagonal = float(np.linalg.norm(bounds[1] - bounds[0]))
    az = np.deg2rad(180.0 + rng.uniform(*how.azimuth_deg, size=n))  # the front faces -x
    el = np.deg2rad(rng.uniform(*how.elevation_deg, size=n))
    dist = rng.uniform(*how.distance, size=n) * diagonal
    eyes = centre + dist[:, None] * np.c_[np.cos(el) * np.cos(az), np.cos(el) * np.sin(az),
                                         np.sin(el)]
    targets = centre + rng.normal(0.0, how.lookat_jitter, size=(n, 3))
    return np.stack([look_at(e, t) for e, t in zip(eyes, targets, strict=True)])
