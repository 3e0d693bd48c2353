"""Geometry of the 2-sphere: geodesic distance, log/exp maps and the batched Fréchet mean."""

from __future__ import annotations

from typing import NamedTuple

import torch

from vitacman.geometry._backend import as_tensor, float_dtype, numpy_io

_EPS = 1e-12


def _dot(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return (a * b).sum(-1)


@numpy_io
def normalize(v: torch.Tensor, eps: float = _EPS) -> tuple[torch.Tensor, torch.Tensor]:
    """(..., 3) vectors -> (unit vectors, valid); zero-length or non-finite ones are invalid (0)."""
    v = as_tensor(v)
    norm = torch.linalg.vector_norm(v, dim=-1)
    valid = torch.isfinite(norm) & (norm > eps)
    unit = torch.where(valid[..., None], v / torch.where(valid, norm, 1.0)[..., None], 0.0)
    return unit, valid


@numpy_io
def geodesic_distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Arc length in radians between unit vectors (..., 3); atan2 form, accurate near 0 and pi."""
    a, b = as_tensor(a), as_tensor(b)
    return torch.atan2(torch.linalg.vector_norm(torch.cross(a, b, dim=-1), dim=-1), _dot(a, b))


@numpy_io
def log_map(mu: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """Tangent vector at mu (..., 3) pointing to x (..., 3) with length = geodesic distance.

    At the antipode (the cut locus) the log map is undefined; it is returned as 0 there.
    """
    mu, x = as_tensor(mu), as_tensor(x)
    cos = _dot(mu, x)
    perp = x - cos[..., None] * mu
    sin = torch.linalg.vector_norm(perp, dim=-1)
    theta = torch.atan2(sin, cos)
    scale = torch.where(sin > _EPS, theta / torch.where(sin > _EPS, sin, 1.0), 1.0)
    return torch.where((sin > _EPS) | (cos > 0), 1.0, 0.0)[..., None] * scale[..., None] * perp


@numpy_io
def exp_map(mu: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Point reached from mu (..., 3) along tangent vector v (..., 3) by arc length |v|."""
    mu, v = as_tensor(mu), as_tensor(v)
    theta = torch.linalg.vector_norm(v, dim=-1)
    sinc = torch.where(theta > _EPS, torch.sin(theta) / torch.where(theta > _EPS, theta, 1.0), 1.0)
    out = torch.cos(theta)[..., None] * mu + sinc[..., None] * v
    return out / torch.linalg.vector_norm(out, dim=-1, keepdim=True)


class FrechetMean(NamedTuple):
    """mean (..., 3) unit vector, valid (...), iterations (...) run, cost (...) in rad^2.

    Invalid (mean = 0): no direction with positive weight, a set whose resultant vanishes
    (antipodal or balanced: the mean is not unique), a direction on the cut locus of the
    result, or no convergence within max_iter.
    """

    mean: torch.Tensor
    valid: torch.Tensor
    iterations: torch.Tensor
    cost: torch.Tensor


def _weighted_cost(mu: torch.Tensor, dirs: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """sum_i w_i d(mu, x_i)^2 for candidates mu (..., C, 3), dirs (..., N, 3), w (..., N)."""
    cos = (mu @ dirs.transpose(-1, -2)).clamp(-1.0, 1.0)  # (..., C, N)
    return (torch.arccos(cos) ** 2 * w[..., None, :]).sum(-1)


@numpy_io
def frechet_mean_s2(
    dirs: torch.Tensor,
    weights: torch.Tensor | None = None,
    max_iter: int = 200,
    tol: float = 1e-10,
    n_starts: int = 16,
) -> FrechetMean:
    """Geodesic Fréchet mean argmin_mu sum_i w_i arccos(mu . x_i)^2 on S^2, batched.

    dirs: (..., N, 3) directions (normalised here; zero or non-finite ones get weight 0);
    weights: (..., N) >= 0. Riemannian gradient iteration mu <- exp_mu(mean_i w_i log_mu(x_i))
    from the normalised arithmetic mean (concentrated sets) or the best of it and `n_starts`
    data points (spread sets), until the Riemannian gradient is below `tol` rad. Computed in
    float64; `cost` is the weighted mean squared arc length at the result.
    """
    dirs = as_tensor(dirs)
    if dirs.ndim < 2 or dirs.shape[-1] != 3:
        raise ValueError(f"frechet_mean_s2: dirs must be (..., N, 3), got {tuple(dirs.shape)}")
    out_dtype = float_dtype(dirs)
    dirs = dirs.to(torch.float64)
    w = torch.ones(dirs.shape[:-1], dtype=torch.float64) if weights is None else as_tensor(
        weights, torch.float64
    )
    if w.shape != dirs.shape[:-1]:
        raise ValueError(f"frechet_mean_s2: weights must be {tuple(dirs.shape[:-1])}, "
                         f"got {tuple(w.shape)}")
    dirs, ok = normalize(dirs)
    w = torch.where(ok & torch.isfinite(w) & (w > 0), w, 0.0)
    w_sum = w.sum(-1)
    has_weight = w_sum > 0
    w = w / torch.where(has_weight, w_sum, 1.0)[..., None]

    resultant = (w[..., None] * dirs).sum(-2)
    resultant_len = torch.linalg.vector_norm(resultant, dim=-1)
    n = dirs.shape[-2]
    if n == 0:
        batch = dirs.shape[:-2]
        zeros = torch.zeros(batch, dtype=torch.float64)
        return FrechetMean(torch.zeros(*batch, 3, dtype=out_dtype), zeros.bool(),
                           zeros.long(), zeros.to(out_dtype))

    # Start: the normalised arithmetic mean when the directions are concentrated (resultant
    # length >= 0.9: all in a cap where it lies in the iteration's basin); otherwise the best of
    # it and evenly spaced data points with positive weight (a robust start for spread sets).
    arith = resultant / resultant_len.clamp_min(_EPS)[..., None]
    mu = arith
    if bool((resultant_len < 0.9).any()):
        stride = max(1, n // n_starts)
        picks = dirs[..., ::stride, :][..., :n_starts, :]
        pick_w = w[..., ::stride][..., :n_starts]
        candidates = torch.cat([arith[..., None, :], picks], dim=-2)
        cost = _weighted_cost(candidates, dirs, w)
        usable = torch.cat([(resultant_len > _EPS)[..., None], pick_w > 0], dim=-1)
        cost = torch.where(usable, cost, torch.inf)
        mu = torch.take_along_dim(candidates, cost.argmin(-1)[..., None, None], dim=-2)[..., 0, :]

    iterations = torch.zeros(dirs.shape[:-2], dtype=torch.long)
    converged = ~has_weight
    for _ in range(max_iter):
        grad = (w[..., None] * log_map(mu[..., None, :], dirs)).sum(-2)
        grad_norm = torch.linalg.vector_norm(grad, dim=-1)
        done = converged | (grad_norm < tol)
        step = torch.where(done[..., None], 0.0, grad)
        mu = exp_map(mu, step)
        iterations = iterations + (~done).long()
        converged = done
        if bool(converged.all()):
            break

    # within 1e-6 rad of the antipode: cos(pi - 1e-6) = -(1 - 5e-13)
    on_cut_locus = (((dirs @ mu[..., None])[..., 0] < -(1.0 - 5e-13)) & (w > 0)).any(-1)
    valid = has_weight & converged & (resultant_len > 1e-9) & ~on_cut_locus
    cost = _weighted_cost(mu[..., None, :], dirs, w)[..., 0]
    mean = torch.where(valid[..., None], mu, 0.0)
    return FrechetMean(mean.to(out_dtype), valid, iterations, cost.to(out_dtype))
