"""Batched weighted Kabsch: the proper rigid transform that best maps src onto dst.

Solved with Horn's quaternion formulation: the optimal rotation is the eigenvector of the
largest eigenvalue of a symmetric 4x4 matrix N built from the cross-covariance. The eigenvalue
is found by Newton's method on N's characteristic polynomial, started above the largest root so
that it converges monotonically onto it (as in the QCP algorithm), and the eigenvector is read
off the adjugate of (N - lambda I). Every step is a handful of tensor operations over the whole
batch, with no per-element LAPACK call, so thousands of small fits (one per point of a part)
take milliseconds. The result is always a proper rotation (det = +1): never a reflection.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import torch

from vitacman.geometry._backend import as_tensor, float_dtype, numpy_io

# Relative tolerances on the source spread (collinearity) and on the eigen-gap (ambiguous fit).
COLLINEAR_TOL = 1e-9
AMBIGUOUS_TOL = 1e-12
_NEWTON_STEPS = 60


class KabschResult(NamedTuple):
    """R (..., 3, 3), t (..., 3) with dst ~ R @ src + t, and valid (...) per batch element.

    Invalid elements (fewer than 3 distinct or collinear source points, zero total weight,
    non-finite input, or a fit with no unique optimum) carry R = I, t = 0.
    """

    R: torch.Tensor
    t: torch.Tensor
    valid: torch.Tensor


# Horn's N (4x4, row-major) as a linear map of M = sum w x y^T (3x3, row-major: M[a, b] = S_ab).
_HORN = [
    {0: 1, 4: 1, 8: 1}, {5: 1, 7: -1}, {6: 1, 2: -1}, {1: 1, 3: -1},
    {5: 1, 7: -1}, {0: 1, 4: -1, 8: -1}, {1: 1, 3: 1}, {6: 1, 2: 1},
    {6: 1, 2: -1}, {1: 1, 3: 1}, {0: -1, 4: 1, 8: -1}, {5: 1, 7: 1},
    {1: 1, 3: -1}, {6: 1, 2: 1}, {5: 1, 7: 1}, {0: -1, 4: -1, 8: 1},
]
# 2x2 minors of a 4x4 matrix A: s_k from rows (0, 1), c_k from rows (2, 3), columns (i, j) =
# (0,1) (0,2) (0,3) (1,2) (1,3) (2,3). det A = sum_k sign_k s_k c_(5-k).
_PAIRS = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
_DET_SIGN = [1.0, -1.0, 1.0, 1.0, -1.0, 1.0]
# adj(A)[r][c] = sum of three terms sign * A[entry] * minor[m] (minors 0-5: s, 6-11: c).
_ADJ = [
    [(1, 5, 11), (-1, 6, 10), (1, 7, 9)], [(-1, 1, 11), (1, 2, 10), (-1, 3, 9)],
    [(1, 13, 5), (-1, 14, 4), (1, 15, 3)], [(-1, 9, 5), (1, 10, 4), (-1, 11, 3)],
    [(-1, 4, 11), (1, 6, 8), (-1, 7, 7)], [(1, 0, 11), (-1, 2, 8), (1, 3, 7)],
    [(-1, 12, 5), (1, 14, 2), (-1, 15, 1)], [(1, 8, 5), (-1, 10, 2), (1, 11, 1)],
    [(1, 4, 10), (-1, 5, 8), (1, 7, 6)], [(-1, 0, 10), (1, 1, 8), (-1, 3, 6)],
    [(1, 12, 4), (-1, 13, 2), (1, 15, 0)], [(-1, 8, 4), (1, 9, 2), (-1, 11, 0)],
    [(-1, 4, 9), (1, 5, 7), (-1, 6, 6)], [(1, 0, 9), (-1, 1, 7), (1, 2, 6)],
    [(-1, 12, 3), (1, 13, 1), (-1, 14, 0)], [(1, 8, 3), (-1, 9, 1), (1, 10, 0)],
]
# R (3x3, row-major) of a unit quaternion (w, x, y, z) as a linear map of q q^T (row-major).
_QUAT = [
    {0: 1, 5: 1, 10: -1, 15: -1}, {6: 2, 3: -2}, {7: 2, 2: 2},
    {6: 2, 3: 2}, {0: 1, 5: -1, 10: 1, 15: -1}, {11: 2, 1: -2},
    {7: 2, 2: -2}, {11: 2, 1: 2}, {0: 1, 5: -1, 10: -1, 15: 1},
]


@functools.cache
def _constants(dtype: torch.dtype) -> dict[str, torch.Tensor]:
    """The tables above as tensors, built once per dtype."""

    def linear_map(rows: list[dict[int, int]], n_in: int) -> torch.Tensor:
        out = torch.zeros(len(rows), n_in, dtype=dtype)
        for r, terms in enumerate(rows):
            for c, v in terms.items():
                out[r, c] = v
        return out

    return {
        "horn": linear_map(_HORN, 9),
        "quat": linear_map(_QUAT, 16),
        "pair_i": torch.tensor([p[0] for p in _PAIRS]),
        "pair_j": torch.tensor([p[1] for p in _PAIRS]),
        "det_sign": torch.tensor(_DET_SIGN, dtype=dtype)[:, None],
        "adj_sign": torch.tensor([[t[0] for t in row] for row in _ADJ], dtype=dtype)[..., None],
        "adj_entry": torch.tensor([[t[1] for t in row] for row in _ADJ]),
        "adj_minor": torch.tensor([[t[2] for t in row] for row in _ADJ]),
        "diagonal": torch.tensor([1.0 if i % 5 == 0 else 0.0 for i in range(16)],
                                 dtype=dtype)[:, None],
        "eye3": torch.eye(3, dtype=dtype),
    }


def _minors2(a: torch.Tensor) -> torch.Tensor:
    """(16, B) entries of 4x4 matrices -> (12, B): the minors s_0..s_5 then c_0..c_5."""
    const = _constants(a.dtype)
    a = a.reshape(4, 4, -1)
    i, j = const["pair_i"], const["pair_j"]
    s = a[0, i] * a[1, j] - a[1, i] * a[0, j]
    c = a[2, i] * a[3, j] - a[3, i] * a[2, j]
    return torch.cat([s, c])


def _det4(a: torch.Tensor) -> torch.Tensor:
    """Determinants (B,) of 4x4 matrices given as (16, B) entries (row-major)."""
    minors = _minors2(a)
    return (_constants(a.dtype)["det_sign"] * minors[:6] * minors[6:].flip(0)).sum(0)


def _adjugate4(a: torch.Tensor) -> torch.Tensor:
    """(16, B) entries of 4x4 matrices (row-major) -> (16, B) entries of their adjugates."""
    const = _constants(a.dtype)
    minors = _minors2(a)
    return (const["adj_sign"] * a[const["adj_entry"]] * minors[const["adj_minor"]]).sum(1)


def _check(src, other, weights, name: str):
    src, other = as_tensor(src), as_tensor(other)
    if src.shape != other.shape or src.ndim < 2 or src.shape[-1] != 3:
        raise ValueError(f"{name}: both point arrays must be (..., K, 3); got {tuple(src.shape)}"
                         f" and {tuple(other.shape)}")
    w = None if weights is None else as_tensor(weights)
    if w is not None and w.shape != src.shape[:-1]:
        raise ValueError(f"{name}: weights must be {tuple(src.shape[:-1])}, got {tuple(w.shape)}")
    dtype = float_dtype(src, other, w if w is not None and w.is_floating_point() else None)
    return src.to(dtype), other.to(dtype), None if w is None else w.to(dtype)


@numpy_io
def kabsch(src, dst, weights=None) -> KabschResult:
    """Best rigid transform (R, t) minimising sum_i w_i ||R src_i + t - dst_i||^2.

    src, dst: (..., K, 3) corresponding points in the same frame; weights: (..., K), >= 0.
    Computed in float64 unless all inputs are float32. numpy in -> numpy out.
    """
    src, dst, w = _check(src, dst, weights, "kabsch")
    return _fit(src, dst - src, w)


@numpy_io
def kabsch_flow(src, flow, weights=None) -> KabschResult:
    """`kabsch(src, src + flow, weights)`, computed from the displacements directly: for small
    motions the rotation's signal is not lost to rounding in src + flow."""
    src, flow, w = _check(src, flow, weights, "kabsch_flow")
    return _fit(src, flow, w)


def _fit(src: torch.Tensor, disp: torch.Tensor, w: torch.Tensor | None) -> KabschResult:
    """Kabsch of (src, src + disp): src, disp (..., K, 3), w (..., K) or None (uniform)."""
    batch, k, dtype = src.shape[:-2], src.shape[-2], src.dtype
    n = int(torch.tensor(batch).prod()) if batch else 1
    if k == 0 or n == 0:
        eye = torch.eye(3, dtype=dtype).expand(*batch, 3, 3).clone()
        return KabschResult(eye, torch.zeros(*batch, 3, dtype=dtype),
                            torch.zeros(batch, dtype=torch.bool))
    src, disp = src.reshape(n, k, 3), disp.reshape(n, k, 3)
    # Moments of z = [src - src_0, disp] in one batched product; the per-element reference
    # point src_0 keeps the numbers at the scale of the point set, away from rounding trouble.
    ref = src[:, :1, :]
    z = torch.cat([src - ref, disp], dim=-1)  # (B, K, 6)
    if w is None:
        second = z.transpose(1, 2) @ z / k  # E[z z^T] (B, 6, 6)
        first = z.mean(1)  # E[z] (B, 6)
        weights_ok = torch.ones(n, dtype=torch.bool)
    else:
        w = w.reshape(n, k)
        w_sum = w.sum(-1)
        weights_ok = (w_sum > 0) & (w >= 0).all(-1)
        w_norm = w / torch.where(w_sum > 0, w_sum, 1.0)[:, None]
        zw_t = z.transpose(1, 2) * w_norm[:, None, :]
        second = zw_t @ z
        first = zw_t.sum(-1)
    # Entry-major layout: (6, 6, B) and (6, B). NaN and inf in an element's input reach these.
    second = second.permute(1, 2, 0).contiguous()
    first = first.T.contiguous()
    finite = weights_ok & torch.isfinite(second).all(0).all(0) & torch.isfinite(first).all(0)
    if not bool(finite.all()):
        second = torch.where(finite, second, 0.0)
        first = torch.where(finite, first, 0.0)
    mean_x, mean_q = first[:3], first[3:]
    # Covariance of src, and sum w x q^T about the centroids: their sum is the cross-covariance
    # M of (src, dst) (the centroid of q drops out since sum w (x - mean_x) = 0).
    cov = second[:3, :3] - mean_x[:, None] * mean_x[None, :]
    xq = second[:3, 3:] - mean_x[:, None] * mean_q[None, :]
    q_var = second[3:, 3:].diagonal(dim1=0, dim2=1).sum(-1) - (mean_q * mean_q).sum(0)
    M = (cov + xq).reshape(9, n)

    # Source spread: collinear (or coincident) points leave the rotation undetermined.
    tr_cov = cov[0, 0] + cov[1, 1] + cov[2, 2]
    e2 = (cov[0, 0] * cov[1, 1] + cov[0, 0] * cov[2, 2] + cov[1, 1] * cov[2, 2]
          - cov[0, 1] ** 2 - cov[0, 2] ** 2 - cov[1, 2] ** 2)
    spread = (tr_cov > 0) & (e2 > COLLINEAR_TOL * tr_cov**2)

    const = _constants(dtype)
    N = const["horn"] @ M  # (16, B)
    # Characteristic polynomial of N: l^4 + c2 l^2 + c1 l + c0 (tr N = 0, tr N^2 = 4 |M|^2,
    # tr N^3 = 24 det M).
    m = M.reshape(3, 3, n)
    det_m = (m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1])
             - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
             + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]))
    c2 = -2.0 * (M * M).sum(0)
    c1 = -8.0 * det_m
    c0 = _det4(N)
    # Start at (sum w|x|^2 + sum w|y|^2) / 2 >= the largest eigenvalue (Cauchy-Schwarz), so
    # Newton descends monotonically onto it; for near-rigid data it is a step or two away.
    tr_dst = tr_cov + 2.0 * (xq[0, 0] + xq[1, 1] + xq[2, 2]) + q_var
    scale = 0.5 * (tr_cov + tr_dst)
    tiny = scale.clamp_min(1e-300)
    lam = scale.clone()
    for _ in range(_NEWTON_STEPS):
        f = ((lam * lam + c2) * lam + c1) * lam + c0
        df = (4.0 * lam * lam + 2.0 * c2) * lam + c1
        step = torch.where(df > 0, f / torch.where(df > 0, df, 1.0), 0.0)
        lam = lam - step
        if bool((step.abs() <= 1e-12 * tiny).all()):  # quadratic: the next step is ~1e-24
            break

    # Eigenvector of lam: any non-zero column of adj(N - lam I); take the largest.
    adj = _adjugate4(N - const["diagonal"] * lam).reshape(4, 4, n)  # (row, column, B)
    col_sq = (adj * adj).sum(0).T.contiguous()  # (B, 4)
    best = col_sq.argmax(1)
    q = torch.take_along_dim(adj.permute(2, 0, 1), best[:, None, None], dim=2)[..., 0].T
    q_norm = col_sq.gather(1, best[:, None])[:, 0].sqrt()
    unique = q_norm > AMBIGUOUS_TOL * tiny**3
    q = q / torch.where(unique, q_norm, 1.0)

    valid = finite & spread & unique
    qq = (q[:, None] * q[None, :]).reshape(16, n)
    R = (const["quat"] @ qq).T.reshape(n, 3, 3)
    R = torch.where(valid[:, None, None], R, const["eye3"])
    c_src = ref[:, 0, :] + mean_x.T
    t = c_src + mean_q.T - (R @ c_src[..., None])[..., 0]
    t = torch.where(valid[:, None], t, 0.0)
    return KabschResult(R.reshape(*batch, 3, 3), t.reshape(*batch, 3), valid.reshape(batch))
