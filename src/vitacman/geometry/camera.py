"""Pinhole camera helpers in the OpenCV camera frame (x right, y down, z forward), metres.

Images are indexed [v, u] (row, column); pixel centres sit at integer (u, v).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from vitacman.geometry._backend import as_tensor, float_dtype, numpy_io


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics: focal lengths and principal point in pixels, image size."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        if self.fx <= 0 or self.fy <= 0 or self.width <= 0 or self.height <= 0:
            raise ValueError(f"Intrinsics: focal lengths and image size must be positive: {self}")

    @property
    def K(self) -> np.ndarray:
        """The 3x3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_matrix(cls, K, width: int, height: int) -> Intrinsics:
        K = np.asarray(K, dtype=float)
        return cls(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), width, height)

    @classmethod
    def from_fov(cls, fovy: float, width: int, height: int) -> Intrinsics:
        """Square pixels, principal point at the image centre, vertical field of view in rad."""
        f = 0.5 * height / np.tan(0.5 * fovy)
        return cls(f, f, (width - 1) / 2.0, (height - 1) / 2.0, width, height)


def _k_parts(K) -> tuple[float, float, float, float]:
    K = K.K if isinstance(K, Intrinsics) else np.asarray(K, dtype=float)
    return float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])


@numpy_io
def unproject_depth(depth: torch.Tensor, K) -> tuple[torch.Tensor, torch.Tensor]:
    """Depth image (H, W) of z in metres -> camera-frame points (H, W, 3) and valid (H, W).

    Pixels with non-finite or non-positive depth are invalid and get the point (0, 0, 0).
    """
    depth = as_tensor(depth)
    if depth.ndim != 2:
        raise ValueError(f"unproject_depth: depth must be (H, W), got {tuple(depth.shape)}")
    fx, fy, cx, cy = _k_parts(K)
    dtype = float_dtype(depth) if depth.is_floating_point() else torch.float64
    z = depth.to(dtype)
    valid = torch.isfinite(z) & (z > 0)
    z = torch.where(valid, z, 0.0)
    v, u = torch.meshgrid(torch.arange(z.shape[0], dtype=dtype),
                          torch.arange(z.shape[1], dtype=dtype), indexing="ij")
    points = torch.stack([(u - cx) / fx * z, (v - cy) / fy * z, z], dim=-1)
    return points, valid


@numpy_io
def project_points(points: torch.Tensor, K) -> torch.Tensor:
    """Camera-frame points (..., 3) -> pixel coordinates (..., 2) as (u, v)."""
    points = as_tensor(points)
    fx, fy, cx, cy = _k_parts(K)
    z = points[..., 2]
    return torch.stack([fx * points[..., 0] / z + cx, fy * points[..., 1] / z + cy], dim=-1)


@numpy_io
def normals_from_points(
    points: torch.Tensor, valid: torch.Tensor, edge_threshold: float = 0.05
) -> tuple[torch.Tensor, torch.Tensor]:
    """Organised camera-frame points (H, W, 3) -> unit normals (H, W, 3) and valid (H, W).

    The paper's scheme: n = (p[v, u+1] - p[v, u]) x (p[v+1, u] - p[v, u]), flipped to face the
    camera (n . p < 0). Invalid on the last row and column, where a neighbour is invalid, and at
    depth edges: where a neighbour's depth differs by more than edge_threshold * z.
    """
    points, valid = as_tensor(points), as_tensor(valid).bool()
    if points.ndim != 3 or points.shape[-1] != 3 or valid.shape != points.shape[:2]:
        raise ValueError("normals_from_points: points must be (H, W, 3) and valid (H, W), got "
                         f"{tuple(points.shape)} and {tuple(valid.shape)}")
    p = points[:-1, :-1]
    right = points[:-1, 1:] - p
    down = points[1:, :-1] - p
    n = torch.linalg.cross(right, down, dim=-1)
    norm = torch.linalg.vector_norm(n, dim=-1)
    z = p[..., 2].abs()
    smooth = ((points[:-1, 1:, 2] - p[..., 2]).abs() <= edge_threshold * z) & (
        (points[1:, :-1, 2] - p[..., 2]).abs() <= edge_threshold * z
    )
    ok = valid[:-1, :-1] & valid[:-1, 1:] & valid[1:, :-1] & smooth & (norm > 0)
    n = n / torch.where(ok, norm, 1.0)[..., None]
    facing_away = (n * p).sum(-1) > 0
    n = torch.where(facing_away[..., None], -n, n)
    n = torch.where(ok[..., None], n, 0.0)

    normals = torch.zeros_like(points)
    normals[:-1, :-1] = n
    out_valid = torch.zeros_like(valid)
    out_valid[:-1, :-1] = ok
    return normals, out_valid


@numpy_io
def normals_from_depth(
    depth: torch.Tensor, K, edge_threshold: float = 0.05
) -> tuple[torch.Tensor, torch.Tensor]:
    """Depth image (H, W) -> camera-frame normals (H, W, 3) facing the camera, and valid (H, W)."""
    points, valid = unproject_depth(depth, K)
    return normals_from_points(points, valid, edge_threshold)
