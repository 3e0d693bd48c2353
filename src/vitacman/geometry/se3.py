"""Rigid transforms as 4x4 homogeneous matrices (`T_<to>_<from>`), batched over leading dims."""

from __future__ import annotations

import numpy as np
import torch

from vitacman.geometry._backend import as_tensor, float_dtype, numpy_io


@numpy_io
def make_transform(R: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotation and (..., 3) translation -> (..., 4, 4) homogeneous transform."""
    R, t = as_tensor(R), as_tensor(t)
    # numpy's rule: torch.broadcast_shapes imports sympy on first use (a second of start-up)
    batch = np.broadcast_shapes(tuple(R.shape[:-2]), tuple(t.shape[:-1]))
    T = torch.zeros(*batch, 4, 4, dtype=float_dtype(R, t))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


@numpy_io
def invert_transform(T: torch.Tensor) -> torch.Tensor:
    """Inverse of (..., 4, 4) rigid transforms, using R^T instead of a general inverse."""
    T = as_tensor(T)
    R_inv = T[..., :3, :3].transpose(-1, -2)
    return make_transform(R_inv, -(R_inv @ T[..., :3, 3:4])[..., 0])


@numpy_io
def apply_transform(T: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """Apply (..., 4, 4) transforms to (..., N, 3) points -> (..., N, 3)."""
    T, points = as_tensor(T), as_tensor(points)
    return points @ T[..., :3, :3].transpose(-1, -2) + T[..., None, :3, 3]


@numpy_io
def axis_angle_to_matrix(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Rodrigues' formula: (..., 3) axes (normalised here) and (...) angles -> (..., 3, 3)."""
    axis, angle = as_tensor(axis), as_tensor(angle)
    dtype = float_dtype(axis, angle if angle.is_floating_point() else None)
    axis = axis.to(dtype)
    angle = angle.to(dtype)
    axis = axis / torch.linalg.vector_norm(axis, dim=-1, keepdim=True)
    K = skew(axis)
    s, c = torch.sin(angle)[..., None, None], torch.cos(angle)[..., None, None]
    eye = torch.eye(3, dtype=dtype).expand(K.shape)
    return eye + s * K + (1.0 - c) * (K @ K)


@numpy_io
def skew(v: torch.Tensor) -> torch.Tensor:
    """(..., 3) vectors -> (..., 3, 3) cross-product matrices, skew(a) @ b = a x b."""
    v = as_tensor(v)
    x, y, z = v.unbind(-1)
    zero = torch.zeros_like(x)
    return torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).reshape(*x.shape, 3, 3)


@numpy_io
def direction_at_point(
    R: torch.Tensor, t: torch.Tensor, g: torch.Tensor, min_displacement: float = 1e-12
) -> tuple[torch.Tensor, torch.Tensor]:
    """The paper's d = ((R - I) g + t) / ||(R - I) g + t||, batched over leading dims.

    R (..., 3, 3), t (..., 3), g (..., 3) broadcast together. Returns (d (..., 3), valid (...)):
    a displacement shorter than min_displacement (g does not move) is invalid, with d = 0.
    """
    R, t, g = as_tensor(R), as_tensor(t), as_tensor(g)
    dtype = float_dtype(R, t, g)
    R, t, g = R.to(dtype), t.to(dtype), g.to(dtype)
    disp = (R @ g[..., None])[..., 0] - g + t
    norm = torch.linalg.vector_norm(disp, dim=-1)
    valid = torch.isfinite(norm) & (norm > min_displacement)
    d = torch.where(valid[..., None], disp / torch.where(valid, norm, 1.0)[..., None], 0.0)
    return d, valid
