"""The von Mises-Fisher distribution on S^2: fit, log-density, sampling.

p(x) = kappa / (4 pi sinh kappa) * exp(kappa mu^T x).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch

from vitacman.geometry._backend import as_tensor, numpy_io
from vitacman.geometry.sphere import frechet_mean_s2, normalize

MAX_KAPPA = 1e10  # concentration reported when the samples coincide to rounding


class VonMisesFisher(NamedTuple):
    """mu (..., 3) mean direction, kappa (...) >= 0 concentration, valid (...)."""

    mu: torch.Tensor
    kappa: torch.Tensor
    valid: torch.Tensor


def mean_resultant_length(kappa: torch.Tensor) -> torch.Tensor:
    """A_3(kappa) = E[mu^T x] = coth(kappa) - 1/kappa, stable for small and large kappa."""
    kappa = as_tensor(kappa, torch.float64)
    small = kappa < 1e-3
    k = torch.where(small, 1.0, kappa)
    # coth(k) = (1 + e^{-2k}) / (1 - e^{-2k})
    e = torch.exp(-2.0 * k)
    large = (1.0 + e) / (-torch.expm1(-2.0 * k)) - 1.0 / k
    return torch.where(small, kappa / 3.0 - kappa**3 / 45.0, large)


def kappa_from_resultant(r: torch.Tensor, iters: int = 200) -> torch.Tensor:
    """Solve A_3(kappa) = r for kappa (the maximum-likelihood concentration), by bisection."""
    r = as_tensor(r, torch.float64).clamp(0.0, 1.0)
    lo = torch.full_like(r, -12.0)  # bisection on log10 kappa
    hi = torch.full_like(r, math.log10(MAX_KAPPA))
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        above = mean_resultant_length(10.0**mid) > r
        hi = torch.where(above, mid, hi)
        lo = torch.where(above, lo, mid)
    return 10.0 ** (0.5 * (lo + hi))


@numpy_io
def fit_vmf(
    dirs: torch.Tensor,
    weights: torch.Tensor | None = None,
    kappa_estimator: str = "stein",
    mean_estimator: str = "frechet",
) -> VonMisesFisher:
    """Fit a vMF to directions (..., N, 3) with optional weights (..., N).

    mean_estimator: "frechet" (geodesic Fréchet mean, the paper's estimator) or "mle" (the
    normalised resultant). kappa_estimator: "stein" (Stein's method of moments,
    kappa = (d-1) mu^T P xbar / (mu^T P P mu), P = I - E[x x^T]) or "mle" (A_3(kappa) = |xbar|).
    """
    if kappa_estimator not in ("stein", "mle"):
        raise ValueError(
            f"fit_vmf: kappa_estimator must be 'stein' or 'mle', got {kappa_estimator!r}")
    if mean_estimator not in ("frechet", "mle"):
        raise ValueError(
            f"fit_vmf: mean_estimator must be 'frechet' or 'mle', got {mean_estimator!r}")
    dirs = as_tensor(dirs, torch.float64)
    w = torch.ones(dirs.shape[:-1], dtype=torch.float64) if weights is None else as_tensor(
        weights, torch.float64
    )
    x, ok = normalize(dirs)
    w = torch.where(ok & (w > 0), w, 0.0)
    w_sum = w.sum(-1)
    w = w / torch.where(w_sum > 0, w_sum, 1.0)[..., None]
    x_bar = (w[..., None] * x).sum(-2)

    if mean_estimator == "frechet":
        frechet = frechet_mean_s2(x, w)
        mu, valid = frechet.mean, frechet.valid
    else:
        mu, valid = normalize(x_bar)
        valid = valid & (w_sum > 0)

    # Mean squared arc length to mu: for a vMF it is ~ 2 / kappa when kappa is large. Below
    # 2 / MAX_KAPPA the samples coincide to rounding and no moment estimate is meaningful.
    cos = (x @ mu[..., None])[..., 0].clamp(-1.0, 1.0)
    spread = (w * torch.arccos(cos) ** 2).sum(-1)
    if kappa_estimator == "stein":
        second = torch.einsum("...n,...ni,...nj->...ij", w, x, x)
        P = torch.eye(3, dtype=torch.float64) - second
        P_mu = (P @ mu[..., None])[..., 0]
        num = 2.0 * (P_mu * x_bar).sum(-1)
        den = (P_mu * P_mu).sum(-1)
        kappa = torch.where(den > 1e-300, num / torch.where(den > 1e-300, den, 1.0), MAX_KAPPA)
    else:
        kappa = kappa_from_resultant(torch.linalg.vector_norm(x_bar, dim=-1))
    kappa = torch.where(spread < 2.0 / MAX_KAPPA, MAX_KAPPA, kappa.clamp(0.0, MAX_KAPPA))
    kappa = torch.where(valid, kappa, 0.0)
    return VonMisesFisher(mu, kappa, valid)


def _log_sinh(k: torch.Tensor) -> torch.Tensor:
    """log(sinh k) for k > 0 without overflow."""
    return k + torch.log(-torch.expm1(-2.0 * k)) - math.log(2.0)


@numpy_io
def vmf_log_density(x: torch.Tensor, mu: torch.Tensor, kappa: torch.Tensor) -> torch.Tensor:
    """log p(x) for unit x (..., 3), mean mu (..., 3), concentration kappa (...), per unit area."""
    x, mu = as_tensor(x, torch.float64), as_tensor(mu, torch.float64)
    kappa = as_tensor(kappa, torch.float64)
    small = kappa < 1e-8
    k = torch.where(small, 1.0, kappa)
    log_norm = torch.where(small, -math.log(4 * math.pi),
                           torch.log(k) - math.log(4 * math.pi) - _log_sinh(k))
    return log_norm + kappa * (x * mu).sum(-1)


@numpy_io
def sample_vmf(
    mu: torch.Tensor, kappa: float | torch.Tensor, n: int, generator: torch.Generator | None = None
) -> torch.Tensor:
    """n samples (n, 3) from vMF(mu, kappa) on S^2 by exact inversion of the cosine's law."""
    mu = normalize(as_tensor(mu, torch.float64))[0]
    kappa = float(kappa)
    u = torch.rand(n, dtype=torch.float64, generator=generator)
    if kappa < 1e-8:
        w = 2.0 * u - 1.0
    else:
        # inverse CDF of w = mu^T x, density ~ exp(kappa w) on [-1, 1]
        w = 1.0 + torch.log(u + (1.0 - u) * math.exp(-2.0 * kappa)) / kappa
    w = w.clamp(-1.0, 1.0)
    phi = 2.0 * math.pi * torch.rand(n, dtype=torch.float64, generator=generator)
    # orthonormal basis (e1, e2) of the plane orthogonal to mu
    helper = torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)
    if abs(float(mu[0])) > 0.9:
        helper = torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64)
    e1 = normalize(torch.linalg.cross(mu, helper))[0]
    e2 = torch.linalg.cross(mu, e1)
    s = torch.sqrt((1.0 - w * w).clamp_min(0.0))
    return (w[:, None] * mu + s[:, None] * (torch.cos(phi)[:, None] * e1
                                             + torch.sin(phi)[:, None] * e2))
