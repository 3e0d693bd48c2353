"""Motion of a single joint: its rigid transform and the true interaction direction at a point.

Joint parameters are given in one frame (e.g. the camera frame): a unit axis and, for revolute
joints, a point on the axis. `sign` (+1 or -1) is the opening sense along the axis.
"""

from __future__ import annotations

import numpy as np
import torch

from vitacman.geometry._backend import as_tensor, float_dtype, numpy_io
from vitacman.geometry.se3 import axis_angle_to_matrix, make_transform

JOINT_TYPES = ("revolute", "prismatic")


def closed_limit(lower, upper) -> np.ndarray:
    """The closed joint position of each joint (broadcast shapes): the limit nearer 0."""
    lower, upper = np.asarray(lower, np.float64), np.asarray(upper, np.float64)
    return np.where(np.abs(lower) <= np.abs(upper), lower, upper)


def _check_type(joint_type: str) -> None:
    if joint_type not in JOINT_TYPES:
        raise ValueError(f"joint type must be one of {JOINT_TYPES}, got {joint_type!r}")


@numpy_io
def joint_transform(joint_type: str, axis, origin, amount) -> torch.Tensor:
    """(..., 4, 4) transform moving the child by `amount` (rad or m) about/along the axis."""
    _check_type(joint_type)
    axis, origin, amount = as_tensor(axis), as_tensor(origin), as_tensor(amount)
    dtype = float_dtype(axis, origin)
    axis = axis.to(dtype) / torch.linalg.vector_norm(axis.to(dtype), dim=-1, keepdim=True)
    amount = amount.to(dtype)
    if joint_type == "prismatic":
        R = torch.eye(3, dtype=dtype).expand(*axis.shape[:-1], 3, 3)
        return make_transform(R, axis * amount[..., None])
    R = axis_angle_to_matrix(axis, amount)
    origin = origin.to(dtype)
    return make_transform(R, origin - (R @ origin[..., None])[..., 0])


@numpy_io
def joint_direction(joint_type: str, axis, origin, point, sign=1.0) -> torch.Tensor:
    """Unit direction (..., 3) in which `point` starts to move when the joint opens.

    Revolute: sign * axis x (point - origin), normalised; prismatic: sign * axis. A point on a
    revolute axis has no direction: the result is 0 there.
    """
    _check_type(joint_type)
    axis, point = as_tensor(axis), as_tensor(point)
    dtype = float_dtype(axis, point)
    axis = axis.to(dtype) / torch.linalg.vector_norm(axis.to(dtype), dim=-1, keepdim=True)
    sign = as_tensor(sign).to(dtype)
    if joint_type == "prismatic":
        d = axis.expand(np.broadcast_shapes(tuple(axis.shape), tuple(point.shape)))
    else:
        lever = point.to(dtype) - as_tensor(origin).to(dtype)
        d = torch.linalg.cross(*torch.broadcast_tensors(axis, lever), dim=-1)
    norm = torch.linalg.vector_norm(d, dim=-1, keepdim=True)
    return torch.where(norm > 1e-12, sign[..., None] * d / norm.clamp_min(1e-12), 0.0)
