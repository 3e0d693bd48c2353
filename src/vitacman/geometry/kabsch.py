"""Batched weighted Kabsch: the proper rigid transform that best maps src onto dst.

Solved with Horn's quaternion formulation: the optimal rotation is the eigenvector of the
largest eigenvalue of a symmetric 4x4 matrix N built from the cross-covariance. The eigenvalue
is found by Newton's method on N's characteristic polynomial, started above the largest root so
that it converges monotonically onto it (as in the QCP algorithm), and the eigenvector is read
off the adjugate of (N - lambda I). Every step is a handful of array operations over the whole
batch, with no per-element LAPACK call, so thousands of small fits (one per point of a part)
take milliseconds: the moments are torch batched products (on the input's device), the per-element
algebra is float64 numpy (much cheaper per operation than torch on (B,) vectors). The result is
always a proper rotation (det = +1): never a reflection. Not differentiable.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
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


def _linear_map(rows: list[dict[int, int]], n_in: int) -> np.ndarray:
    out = np.zeros((len(rows), n_in))
    for r, terms in enumerate(rows):
        for c, v in terms.items():
            out[r, c] = v
    return out


_HORN_MAP = _linear_map(_HORN, 9)
_QUAT_MAP = _linear_map(_QUAT, 16)
_PAIR_I = np.array([p[0] for p in _PAIRS])
_PAIR_J = np.array([p[1] for p in _PAIRS])
_DET_SIGN_COL = np.array(_DET_SIGN)[:, None]
_ADJ_SIGN = np.array([[t[0] for t in row] for row in _ADJ], dtype=float)[..., None]
_ADJ_ENTRY = np.array([[t[1] for t in row] for row in _ADJ])
_ADJ_MINOR = np.array([[t[2] for t in row] for row in _ADJ])
_DIAGONAL = np.array([1.0 if i % 5 == 0 else 0.0 for i in range(16)])[:, None]


def _minors2(a: np.ndarray) -> np.ndarray:
    """(16, B) entries of 4x4 matrices -> (12, B): the minors s_0..s_5 then c_0..c_5."""
    a = a.reshape(4, 4, -1)
    s = a[0, _PAIR_I] * a[1, _PAIR_J] - a[1, _PAIR_I] * a[0, _PAIR_J]
    c = a[2, _PAIR_I] * a[3, _PAIR_J] - a[3, _PAIR_I] * a[2, _PAIR_J]
    return np.concatenate([s, c])


def _det4(a: np.ndarray) -> np.ndarray:
    """Determinants (B,) of 4x4 matrices given as (16, B) entries (row-major)."""
    minors = _minors2(a)
    return (_DET_SIGN_COL * minors[:6] * minors[6:][::-1]).sum(0)


def _adjugate4(a: np.ndarray) -> np.ndarray:
    """(16, B) entries of 4x4 matrices (row-major) -> (16, B) entries of their adjugates."""
    minors = _minors2(a)
    return (_ADJ_SIGN * a[_ADJ_ENTRY] * minors[_ADJ_MINOR]).sum(1)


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
    """Kabsch of (src, src + disp): src, disp (..., K, 3), w (..., K) or None (uniform).

    The moments are batched matrix products in torch; the per-element algebra that follows
    runs in float64 numpy, whose per-operation cost is a fraction of torch's on (B,) vectors.
    """
    batch, k, dtype, device = src.shape[:-2], src.shape[-2], src.dtype, src.device
    n = int(np.prod(batch)) if batch else 1
    if k == 0 or n == 0:
        eye = torch.eye(3, dtype=dtype).expand(*batch, 3, 3).clone()
        return KabschResult(eye, torch.zeros(*batch, 3, dtype=dtype),
                            torch.zeros(batch, dtype=torch.bool))
    src = src.detach().reshape(n, k, 3).double()
    disp = disp.detach().reshape(n, k, 3).double()
    # Moments of z = [src - src_0, disp] in one batched product; the per-element reference
    # point src_0 keeps the numbers at the scale of the point set, away from rounding trouble.
    ref = src[:, :1, :]
    z = torch.cat([src - ref, disp], dim=-1)  # (B, K, 6)
    if w is None:
        second = z.transpose(1, 2) @ z / k  # E[z z^T] (B, 6, 6)
        first = z.mean(1)  # E[z] (B, 6)
        weights_ok = np.ones(n, dtype=bool)
    else:
        w = w.detach().reshape(n, k).double()
        w_sum = w.sum(-1)
        weights_ok = ((w_sum > 0) & (w >= 0).all(-1)).cpu().numpy()
        w_norm = w / torch.where(w_sum > 0, w_sum, 1.0)[:, None]
        zw_t = z.transpose(1, 2) * w_norm[:, None, :]
        second = zw_t @ z
        first = zw_t.sum(-1)
    R, t, valid = _solve(second.reshape(n, 36).T.cpu().numpy(), first.T.cpu().numpy(),
                         weights_ok, ref[:, 0, :].cpu().numpy())
    return KabschResult(torch.from_numpy(R).to(device, dtype).reshape(*batch, 3, 3),
                        torch.from_numpy(t).to(device, dtype).reshape(*batch, 3),
                        torch.from_numpy(valid).to(device).reshape(batch))


def kabsch_flow_neighbourhoods(points: np.ndarray, flow: np.ndarray,
                               neighbourhoods: np.ndarray) -> KabschResult:
    """`kabsch_flow(points[idx], flow[idx])` for every row of neighbourhoods idx (M, K) of
    indices into points (N, 3) and flow (N, 3), one frame: numpy float64 R (M, 3, 3), t (M, 3),
    valid (M,). The moments of every neighbourhood are one sparse product of per-point moments
    (about the points' centroid: at the scale of the point set) instead of (M, K, 6) copies of
    the neighbours: the same fits to rounding (~1e-12 relative), ~10x faster at K = 128."""
    from scipy.sparse import csr_matrix

    points, flow = np.asarray(points, np.float64), np.asarray(flow, np.float64)
    idx = np.asarray(neighbourhoods)
    if points.ndim != 2 or points.shape[1] != 3 or flow.shape != points.shape:
        raise ValueError(f"kabsch_flow_neighbourhoods: points and flow must be (N, 3); got "
                         f"{points.shape} and {flow.shape}")
    if idx.ndim != 2 or (idx.size and not 0 <= idx.min() <= idx.max() < len(points)):
        raise ValueError(f"kabsch_flow_neighbourhoods: neighbourhoods must be (M, K) indices "
                         f"into the {len(points)} points, got shape {idx.shape}")
    m, k = idx.shape
    if k == 0 or m == 0:
        return KabschResult(np.tile(np.eye(3), (m, 1, 1)), np.zeros((m, 3)), np.zeros(m, bool))
    finite = np.isfinite(points).all(1) & np.isfinite(flow).all(1)
    centre = points[finite].mean(0) if finite.any() else np.zeros(3)
    x = points - centre

    def outer(a, b):
        return (a[:, :, None] * b[:, None, :]).reshape(-1, 9)

    per_point = np.concatenate([x, flow, outer(x, x), outer(x, flow), outer(flow, flow)], 1)
    mean = csr_matrix((np.full(idx.size, 1.0 / k), idx.ravel(), np.arange(0, idx.size + 1, k)),
                      shape=(m, len(points))) @ per_point  # (M, 33): E over each neighbourhood
    second = np.empty((m, 6, 6))
    second[:, :3, :3] = mean[:, 6:15].reshape(m, 3, 3)
    second[:, :3, 3:] = mean[:, 15:24].reshape(m, 3, 3)
    second[:, 3:, :3] = second[:, :3, 3:].transpose(0, 2, 1)
    second[:, 3:, 3:] = mean[:, 24:33].reshape(m, 3, 3)
    return KabschResult(*_solve(second.reshape(m, 36).T, mean[:, :6].T, np.ones(m, bool),
                                np.broadcast_to(centre, (m, 3))))


def _solve(second: np.ndarray, first: np.ndarray, weights_ok: np.ndarray,
           ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """R (B, 3, 3), t (B, 3), valid (B,) from the moments E[z z^T] (36, B) and E[z] (6, B) of
    z = [src - ref, disp], ref (B, 3)."""
    n = second.shape[1]
    second = np.ascontiguousarray(second).reshape(6, 6, n)
    first = np.ascontiguousarray(first)
    # NaN and inf anywhere in an element's input reach its moments.
    finite = weights_ok & np.isfinite(second).all((0, 1)) & np.isfinite(first).all(0)
    if not finite.all():
        second = np.where(finite, second, 0.0)
        first = np.where(finite, first, 0.0)
    mean_x, mean_q = first[:3], first[3:]
    # Covariance of src, and sum w x q^T about the centroids: their sum is the cross-covariance
    # M of (src, dst) (the centroid of q drops out since sum w (x - mean_x) = 0).
    cov = second[:3, :3] - mean_x[:, None] * mean_x[None, :]
    xq = second[:3, 3:] - mean_x[:, None] * mean_q[None, :]
    q_var = np.trace(second[3:, 3:]) - (mean_q * mean_q).sum(0)
    M = (cov + xq).reshape(9, n)

    # Source spread: collinear (or coincident) points leave the rotation undetermined.
    tr_cov = cov[0, 0] + cov[1, 1] + cov[2, 2]
    e2 = (cov[0, 0] * cov[1, 1] + cov[0, 0] * cov[2, 2] + cov[1, 1] * cov[2, 2]
          - cov[0, 1] ** 2 - cov[0, 2] ** 2 - cov[1, 2] ** 2)
    spread = (tr_cov > 0) & (e2 > COLLINEAR_TOL * tr_cov**2)

    N = _HORN_MAP @ M  # (16, B)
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
    tiny = np.maximum(scale, 1e-300)
    lam = scale.copy()
    for _ in range(_NEWTON_STEPS):
        f = ((lam * lam + c2) * lam + c1) * lam + c0
        df = (4.0 * lam * lam + 2.0 * c2) * lam + c1
        step = np.divide(f, df, out=np.zeros_like(f), where=df > 0)
        lam -= step
        if (np.abs(step) <= 1e-12 * tiny).all():  # quadratic: the next step is ~1e-24
            break

    # Eigenvector of lam: any non-zero column of adj(N - lam I); take the largest.
    adj = _adjugate4(N - _DIAGONAL * lam).reshape(4, 4, n)  # (row, column, B)
    col_sq = (adj * adj).sum(0)  # (4, B)
    best = col_sq.argmax(0)
    q = np.take_along_axis(adj, best[None, None, :], axis=1)[:, 0]  # (4, B)
    q_norm = np.sqrt(np.take_along_axis(col_sq, best[None, :], axis=0)[0])
    unique = q_norm > AMBIGUOUS_TOL * tiny**3
    q = q / np.where(unique, q_norm, 1.0)

    valid = finite & spread & unique
    qq = (q[:, None] * q[None, :]).reshape(16, n)
    R = (_QUAT_MAP @ qq).T.reshape(n, 3, 3)
    R = np.where(valid[:, None, None], R, np.eye(3))
    c_src = ref + mean_x.T
    t = c_src + mean_q.T - np.einsum("bij,bj->bi", R, c_src)
    t = np.where(valid[:, None], t, 0.0)
    return R, t, valid


def rigid_fit(src: np.ndarray, dst: np.ndarray) -> KabschResult:
    """One fit of (K, 3) numpy points by the 3x3 SVD of their cross-covariance (proper rotation
    by the determinant's sign): the latency path of the tactile controller, tens of
    microseconds where `kabsch`, built for large batches, pays ~1-2 ms of fixed cost per call.
    Invalid (identity) for fewer than 3 points or points on a line. numpy R (3, 3), t (3,)."""
    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3:
        raise ValueError(f"rigid_fit: both point arrays must be (K, 3); got {src.shape} and "
                         f"{dst.shape}")
    c_src, c_dst = src.mean(0), dst.mean(0)
    a = src - c_src
    spread = np.linalg.svd(a, compute_uv=False) if len(src) >= 3 else np.zeros(3)
    if len(src) < 3 or not np.isfinite(spread).all() or spread[1] <= 1e-9 * max(spread[0], 1e-300):
        return KabschResult(np.eye(3), np.zeros(3), np.bool_(False))
    u, _, vt = np.linalg.svd(a.T @ (dst - c_dst))
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    R = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return KabschResult(R, c_dst - R @ c_src, np.bool_(True))
