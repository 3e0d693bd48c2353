"""Batched weighted Kabsch: the proper rigid transform that best maps src onto dst.

Solved with Horn's quaternion formulation: the optimal rotation is the eigenvector of the
largest eigenvalue of a symmetric 4x4 matrix built from the cross-covariance. The eigenvalue is
found by Newton's method on the characteristic polynomial (started above the largest root, so it
converges monotonically onto it, as in the QCP algorithm) and the eigenvector is read off the
adjugate of (N - lambda I). Everything is elementwise over the batch, so thousands of small fits
cost a few vector operations instead of thousands of LAPACK calls. The result is always a proper
rotation (det = +1): reflections are never returned.
"""

from __future__ import annotations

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


def _quaternion_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """(4, B) unit quaternions (w, x, y, z) as rows -> (B, 3, 3) rotation matrices."""
    w, x, y, z = q.unbind(0)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(-1, 3, 3)


def _minors2(a: list[torch.Tensor]) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    """The 2x2 minors of rows (0, 1) and rows (2, 3) of a 4x4 matrix given as 16 entries."""
    a00, a01, a02, a03, a10, a11, a12, a13, a20, a21, a22, a23, a30, a31, a32, a33 = a
    s = [a00 * a11 - a10 * a01, a00 * a12 - a10 * a02, a00 * a13 - a10 * a03,
         a01 * a12 - a11 * a02, a01 * a13 - a11 * a03, a02 * a13 - a12 * a03]
    c = [a20 * a31 - a30 * a21, a20 * a32 - a30 * a22, a20 * a33 - a30 * a23,
         a21 * a32 - a31 * a22, a21 * a33 - a31 * a23, a22 * a33 - a32 * a23]
    return s, c


def _det4(a: list[torch.Tensor]) -> torch.Tensor:
    """Determinant of a 4x4 matrix given as 16 entries (Laplace expansion over 2x2 minors)."""
    s, c = _minors2(a)
    return s[0] * c[5] - s[1] * c[4] + s[2] * c[3] + s[3] * c[2] - s[4] * c[1] + s[5] * c[0]


def _adjugate4(a: list[torch.Tensor]) -> list[torch.Tensor]:
    """Adjugate of a 4x4 matrix given as 16 entries (row-major), as 16 entries (row-major)."""
    a00, a01, a02, a03, a10, a11, a12, a13, a20, a21, a22, a23, a30, a31, a32, a33 = a
    (s0, s1, s2, s3, s4, s5), (c0, c1, c2, c3, c4, c5) = _minors2(a)
    return [
        a11 * c5 - a12 * c4 + a13 * c3, -a01 * c5 + a02 * c4 - a03 * c3,
        a31 * s5 - a32 * s4 + a33 * s3, -a21 * s5 + a22 * s4 - a23 * s3,
        -a10 * c5 + a12 * c2 - a13 * c1, a00 * c5 - a02 * c2 + a03 * c1,
        -a30 * s5 + a32 * s2 - a33 * s1, a20 * s5 - a22 * s2 + a23 * s1,
        a10 * c4 - a11 * c2 + a13 * c0, -a00 * c4 + a01 * c2 - a03 * c0,
        a30 * s4 - a31 * s2 + a33 * s0, -a20 * s4 + a21 * s2 - a23 * s0,
        -a10 * c3 + a11 * c1 - a12 * c0, a00 * c3 - a01 * c1 + a02 * c0,
        -a30 * s3 + a31 * s1 - a32 * s0, a20 * s3 - a21 * s1 + a22 * s0,
    ]


def _check(src: torch.Tensor, other: torch.Tensor, weights, name: str) -> tuple:
    if src.shape != other.shape or src.ndim < 2 or src.shape[-1] != 3:
        raise ValueError(f"{name}: both point arrays must be (..., K, 3); got {tuple(src.shape)}"
                         f" and {tuple(other.shape)}")
    w = None if weights is None else as_tensor(weights)
    if w is not None and w.shape != src.shape[:-1]:
        raise ValueError(f"{name}: weights must be {tuple(src.shape[:-1])}, got {tuple(w.shape)}")
    dtype = float_dtype(src, other, w if w is not None and w.is_floating_point() else None)
    return src.to(dtype), other.to(dtype), None if w is None else w.to(dtype)


@numpy_io
def kabsch(
    src: torch.Tensor, dst: torch.Tensor, weights: torch.Tensor | None = None
) -> KabschResult:
    """Best rigid transform (R, t) minimising sum_i w_i ||R src_i + t - dst_i||^2.

    src, dst: (..., K, 3) corresponding points in the same frame; weights: (..., K), >= 0.
    Computed in float64 unless all inputs are float32. numpy in -> numpy out.
    """
    src, dst, w = _check(as_tensor(src), as_tensor(dst), weights, "kabsch")
    return _fit(src, dst - src, w)


@numpy_io
def kabsch_flow(
    src: torch.Tensor, flow: torch.Tensor, weights: torch.Tensor | None = None
) -> KabschResult:
    """`kabsch(src, src + flow, weights)`, computed from the displacements directly: for small
    motions the rotation's signal is not lost to rounding in src + flow."""
    src, flow, w = _check(as_tensor(src), as_tensor(flow), weights, "kabsch_flow")
    return _fit(src, flow, w)


def _fit(src: torch.Tensor, disp: torch.Tensor, w: torch.Tensor | None) -> KabschResult:
    """Kabsch of (src, src + disp): src, disp (..., K, 3), w (..., K) or None (uniform)."""
    batch, k, dtype = src.shape[:-2], src.shape[-2], src.dtype
    if k == 0:
        eye = torch.eye(3, dtype=dtype).expand(*batch, 3, 3).clone()
        return KabschResult(eye, torch.zeros(*batch, 3, dtype=dtype),
                            torch.zeros(batch, dtype=torch.bool))
    # Moments of z = [src - src_0, disp] in one product; the per-element reference point src_0
    # keeps the numbers at the scale of the point set, away from rounding trouble.
    ref = src[..., :1, :]
    z = torch.cat([src - ref, disp], dim=-1)  # (..., K, 6)
    if w is None:
        second = (z.transpose(-1, -2) @ z).reshape(-1, 36) / k  # E[z z^T], flattened
        first = z.mean(-2).reshape(-1, 6)  # E[z]
        weights_ok = torch.ones(batch, dtype=torch.bool)
    else:
        w_sum = w.sum(-1)
        weights_ok = (w_sum > 0) & (w >= 0).all(-1)
        w_norm = w / torch.where(w_sum > 0, w_sum, 1.0)[..., None]
        zw_t = z.transpose(-1, -2) * w_norm[..., None, :]
        second = (zw_t @ z).reshape(-1, 36)
        first = zw_t.sum(-1).reshape(-1, 6)
    # NaN and inf anywhere in an element's input reach its moments.
    finite = torch.isfinite(second).all(-1) & torch.isfinite(first).all(-1)
    finite = finite.reshape(batch) & weights_ok
    second = torch.nan_to_num(second, 0.0, 0.0, 0.0).T.contiguous()  # (36, B)
    first = torch.nan_to_num(first, 0.0, 0.0, 0.0).T.contiguous()  # (6, B)

    # Centred moments: covariance of src, sum w x q^T (= cross-covariance minus covariance).
    cov = [second[6 * i + j] - first[i] * first[j] for i in range(3) for j in range(3)]
    xq = [second[6 * i + 3 + j] - first[i] * first[3 + j] for i in range(3) for j in range(3)]
    q_var = sum(second[6 * (3 + i) + 3 + i] - first[3 + i] ** 2 for i in range(3))
    Sxx, Sxy, Sxz, Syx, Syy, Syz, Szx, Szy, Szz = (c + q for c, q in zip(cov, xq, strict=True))

    # Source spread: collinear (or coincident) points leave the rotation undetermined.
    tr_cov = cov[0] + cov[4] + cov[8]
    e2 = cov[0] * cov[4] + cov[0] * cov[8] + cov[4] * cov[8] - cov[1] ** 2 - cov[2] ** 2 - cov[5] ** 2
    spread = (tr_cov > 0) & (e2 > COLLINEAR_TOL * tr_cov**2)

    # Horn's symmetric 4x4 matrix, as 16 entries of shape (B,).
    n_ = [
        Sxx + Syy + Szz, Syz - Szy, Szx - Sxz, Sxy - Syx,
        Syz - Szy, Sxx - Syy - Szz, Sxy + Syx, Szx + Sxz,
        Szx - Sxz, Sxy + Syx, -Sxx + Syy - Szz, Syz + Szy,
        Sxy - Syx, Szx + Sxz, Syz + Szy, -Sxx - Syy + Szz,
    ]
    # Its characteristic polynomial l^4 + c2 l^2 + c1 l + c0: tr N = 0, tr N^2 = 4 |M|_F^2,
    # tr N^3 = 24 det M.
    c2 = -2.0 * (Sxx**2 + Sxy**2 + Sxz**2 + Syx**2 + Syy**2 + Syz**2 + Szx**2 + Szy**2 + Szz**2)
    c1 = -8.0 * (Sxx * (Syy * Szz - Syz * Szy) - Sxy * (Syx * Szz - Syz * Szx)
                 + Sxz * (Syx * Szy - Syy * Szx))
    c0 = _det4(n_)
    # Start at (sum w|x|^2 + sum w|y|^2) / 2 >= the largest eigenvalue (Cauchy-Schwarz), so
    # Newton descends monotonically onto it; for near-rigid data it is a step or two away.
    tr_dst = tr_cov + 2.0 * (xq[0] + xq[4] + xq[8]) + q_var
    scale = 0.5 * (tr_cov + tr_dst)
    tiny = scale.clamp_min(1e-300)
    lam = scale.clone()
    for _ in range(_NEWTON_STEPS):
        f = ((lam * lam + c2) * lam + c1) * lam + c0
        df = (4.0 * lam * lam + 2.0 * c2) * lam + c1
        step = torch.where(df > 0, f / torch.where(df > 0, df, 1.0), 0.0)
        lam = lam - step
        if bool((step.abs() <= 1e-15 * tiny).all()):
            break

    # Eigenvector of lam: any non-zero column of adj(N - lam I); take the largest.
    shifted = [n_[i] - lam if i % 5 == 0 else n_[i] for i in range(16)]
    adj = _adjugate4(shifted)
    columns = [torch.stack(adj[j::4]) for j in range(4)]  # (4, B) each
    q, q_norm = columns[0], (columns[0] * columns[0]).sum(0)
    for column in columns[1:]:
        norm = (column * column).sum(0)
        larger = norm > q_norm
        q, q_norm = torch.where(larger, column, q), torch.where(larger, norm, q_norm)
    q_norm = q_norm.sqrt()
    unique = q_norm > AMBIGUOUS_TOL * tiny**3
    q = q / torch.where(unique, q_norm, 1.0)

    valid = finite & spread.reshape(batch) & unique.reshape(batch)
    R = _quaternion_to_matrix(q).reshape(*batch, 3, 3)
    R = torch.where(valid[..., None, None], R, torch.eye(3, dtype=dtype))
    first = first.T.reshape(*batch, 6)
    c_src = ref[..., 0, :] + first[..., :3]
    t = c_src + first[..., 3:] - (R @ c_src[..., None])[..., 0]
    t = torch.where(valid[..., None], t, 0.0)
    return KabschResult(R, t, valid)
