"""Training losses of the flow models. Flows are (B, N, 3); every mean runs over all B*N points.

Vi-TacMan (paper, eq. "loss"), per point i with target q_i and prediction q^_i:

    magnitude = mean_i ||q^_i - q_i||_1 / max(||q_i||_1, eps)
    direction = mean_i [ ||q_i||_2 >= eps ] * (1 - cos(q^_i, q_i))

Zero-flow points (off the moving part, or on a revolute axis) have no relative error and no
direction. The magnitude term keeps them with the denominator clamped to `eps` (metres, L1): a
prediction off the part costs ||q^||_1 / eps, so the network is pushed to exactly zero there,
which is what the paper's "drives equal absolute errors toward zero" asks (with the configs'
`mask_output: true` the network's flow is zero off the part by construction, so there this term
is exactly 0 and eps only matters for the part's points near a revolute axis). The direction term
counts 0 at those points (the cosine is undefined) while the mean still divides by all n points,
the paper's 1/n. The cosine divides by max(||q^||_2, eps), not ||q^||_2: equal to the true
cosine once the prediction is longer than eps, while near q^ = 0 (where training starts) its
gradient stays bounded and points along q, so the prediction grows towards the target instead of
being spun around by a 1/||q^|| tangential gradient that drowns the magnitude term (measured:
with the plain cosine the magnitude term never leaves its zero-prediction value). eps = 1e-3 m
by default: well below the flows of a 0.05 rad / 0.02 m opening away from the axis.

FlowBot3D: target = flow / (largest flow norm over the part), loss = mean_i ||q^_i - q_i||_2^2.
"""

from __future__ import annotations

import torch


def vitacman_flow_loss(pred: torch.Tensor, target: torch.Tensor,
                       eps: float = 1e-3) -> dict[str, torch.Tensor]:
    """{"loss", "magnitude", "direction"} of the paper's loss; see the module docstring."""
    l1 = target.abs().sum(-1)
    magnitude = (pred - target).abs().sum(-1) / l1.clamp_min(eps)
    t_norm = torch.linalg.vector_norm(target, dim=-1)
    p_norm = torch.linalg.vector_norm(pred, dim=-1)
    cos = (pred * target).sum(-1) / (p_norm.clamp_min(eps) * t_norm.clamp_min(eps))
    direction = torch.where(t_norm >= eps, 1.0 - cos, torch.zeros_like(cos))
    magnitude, direction = magnitude.mean(), direction.mean()
    return {"loss": magnitude + direction, "magnitude": magnitude, "direction": direction}


def normalize_flow(flow: torch.Tensor, eps: float = 1e-9) -> torch.Tensor:
    """FlowBot3D's target: flow (B, N, 3) divided by its largest point norm in each cloud
    (the flow is zero off the part, so this is the largest over the part)."""
    peak = torch.linalg.vector_norm(flow, dim=-1).amax(dim=-1)
    return flow / peak.clamp_min(eps)[:, None, None]


def flowbot3d_loss(pred: torch.Tensor, target_normalized: torch.Tensor) -> dict[str, torch.Tensor]:
    """{"loss", "mse"}: FlowBot3D's per-point squared error, averaged over points."""
    mse = ((pred - target_normalized) ** 2).sum(-1).mean()
    return {"loss": mse, "mse": mse}


def end_point_error(pred: torch.Tensor, target: torch.Tensor,
                    mask: torch.Tensor | None = None) -> torch.Tensor:
    """Mean ||q^ - q||_2 over the points where mask (B, N) is true (all points if None)."""
    err = torch.linalg.vector_norm(pred - target, dim=-1)
    if mask is None:
        return err.mean()
    mask = mask.bool()
    return err[mask].mean() if mask.any() else err.new_zeros(())
