"""PointNet++ building blocks in plain torch (no compiled extensions), batched over clouds.

Shapes: B clouds, N points, S sampled centroids, K neighbours, C feature channels. Coordinates
are (B, N, 3) in any metric frame; features are channels-first (B, C, N) as in the original
PointNet++ code. Ops follow the reference CUDA kernels' semantics (Qi et al. 2017):

- `farthest_point_sample`: starts at point 0, then greedily the point farthest from the set.
- `ball_query`: the first K points (in index order) within `radius` of each centroid; slots
  left over repeat the first one found (a centroid is a point of the cloud, so one exists).
- `three_interpolate`: inverse-distance weights of the 3 nearest known points.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn


def square_distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Squared distances (B, N, M) between a (B, N, 3) and b (B, M, 3); never negative.

    Always float32 or wider, also under autocast: radii of 5 cm need more than bf16/fp16.
    """
    dtype = torch.promote_types(torch.promote_types(a.dtype, b.dtype), torch.float32)
    with torch.autocast(a.device.type, enabled=False):
        a, b = a.to(dtype), b.to(dtype)
        d = (a * a).sum(-1, keepdim=True) - 2 * a @ b.transpose(1, 2) + (b * b).sum(-1)[:, None, :]
    return d.clamp_min_(0)


def gather_points(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """x (B, N, C) gathered at idx (B, ...) -> (B, ..., C)."""
    batch = torch.arange(x.shape[0], device=x.device).view(-1, *([1] * (idx.dim() - 1)))
    return x[batch, idx]


def farthest_point_sample(xyz: torch.Tensor, npoint: int) -> torch.Tensor:
    """Indices (B, npoint) of a farthest-point sampling of xyz (B, N, 3), starting at point 0.

    The loop runs over the npoint picks (inherently sequential); each step is batched over
    clouds and points.
    """
    B, N, _ = xyz.shape
    if not 0 < npoint <= N:
        raise ValueError(f"farthest_point_sample: npoint must be in [1, {N}], got {npoint}")
    idx = torch.zeros(B, npoint, dtype=torch.long, device=xyz.device)
    nearest = torch.full((B, N), float("inf"), dtype=xyz.dtype, device=xyz.device)
    batch = torch.arange(B, device=xyz.device)
    last = torch.zeros(B, dtype=torch.long, device=xyz.device)
    for i in range(1, npoint):
        d = ((xyz - xyz[batch, last][:, None, :]) ** 2).sum(-1)
        nearest = torch.minimum(nearest, d)
        last = nearest.argmax(-1)
        idx[:, i] = last
    return idx


def ball_query(xyz: torch.Tensor, centroids: torch.Tensor, radius: float, nsample: int,
               sqdist: torch.Tensor | None = None) -> torch.Tensor:
    """Indices (B, S, nsample) of the first nsample points of xyz (B, N, 3) within `radius` of
    each centroid (B, S, 3), padded with the first one; `sqdist` (B, S, N) may be passed in to
    share it between radii."""
    N = xyz.shape[1]
    if sqdist is None:
        sqdist = square_distance(centroids, xyz)
    order = torch.arange(N, device=xyz.device, dtype=torch.int32).expand_as(sqdist)
    key = torch.where(sqdist <= radius * radius, order, torch.full_like(order, N))
    k = min(nsample, N)
    idx = key.topk(k, dim=-1, largest=False, sorted=True).values.long()
    idx = torch.where(idx == N, idx[..., :1], idx)
    if k < nsample:
        idx = torch.cat([idx, idx[..., :1].expand(*idx.shape[:-1], nsample - k)], dim=-1)
    return idx


def three_interpolate(xyz: torch.Tensor, known_xyz: torch.Tensor, known_feats: torch.Tensor,
                      eps: float = 1e-8) -> torch.Tensor:
    """Features (B, C, N) at xyz (B, N, 3), interpolated from known_feats (B, C, M) at
    known_xyz (B, M, 3) with weights 1/d (Euclidean) of the 3 (or M, if fewer) nearest."""
    M = known_xyz.shape[1]
    if M == 1:
        return known_feats.expand(-1, -1, xyz.shape[1])
    d2, idx = square_distance(xyz, known_xyz).topk(min(3, M), dim=-1, largest=False)
    w = 1.0 / (d2.sqrt() + eps)
    w = w / w.sum(-1, keepdim=True)  # (B, N, 3)
    neighbours = gather_points(known_feats.transpose(1, 2), idx)  # (B, N, 3, C)
    return (w[..., None] * neighbours).sum(2).transpose(1, 2)


def shared_mlp(widths: Sequence[int], dim: int = 2) -> nn.Sequential:
    """1x1 convolutions + batch norm + ReLU over widths[0] -> ... -> widths[-1]."""
    conv, norm = (nn.Conv2d, nn.BatchNorm2d) if dim == 2 else (nn.Conv1d, nn.BatchNorm1d)
    layers: list[nn.Module] = []
    for c_in, c_out in zip(widths[:-1], widths[1:], strict=True):
        layers += [conv(c_in, c_out, 1, bias=False), norm(c_out), nn.ReLU(inplace=True)]
    return nn.Sequential(*layers)


class SetAbstractionMSG(nn.Module):
    """Multi-scale grouping set abstraction: FPS centroids, one ball query + shared MLP + max
    pool per radius, outputs concatenated. Relative coordinates (p - centroid) are always
    prepended to the grouped features ("use_xyz")."""

    def __init__(self, npoint_ratio: int, radii: Sequence[float], nsamples: Sequence[int],
                 in_channels: int, mlps: Sequence[Sequence[int]]):
        super().__init__()
        if not len(radii) == len(nsamples) == len(mlps):
            raise ValueError("SetAbstractionMSG: radii, nsamples and mlps need one entry per scale")
        self.npoint_ratio, self.radii, self.nsamples = npoint_ratio, list(radii), list(nsamples)
        self.mlps = nn.ModuleList(shared_mlp([in_channels + 3, *widths]) for widths in mlps)
        self.out_channels = sum(widths[-1] for widths in mlps)

    def forward(self, xyz: torch.Tensor, feats: torch.Tensor | None):
        """xyz (B, N, 3), feats (B, C, N) or None -> centroids (B, S, 3), feats (B, C', S)."""
        npoint = max(1, xyz.shape[1] // self.npoint_ratio)
        centroids = gather_points(xyz, farthest_point_sample(xyz, npoint))
        sqdist = square_distance(centroids, xyz)
        point_feats = None if feats is None else feats.transpose(1, 2)  # (B, N, C)
        out = []
        for radius, nsample, mlp in zip(self.radii, self.nsamples, self.mlps, strict=True):
            idx = ball_query(xyz, centroids, radius, nsample, sqdist)
            grouped = gather_points(xyz, idx) - centroids[:, :, None, :]  # (B, S, K, 3)
            if point_feats is not None:
                grouped = torch.cat([grouped, gather_points(point_feats, idx)], dim=-1)
            h = mlp(grouped.permute(0, 3, 1, 2))  # (B, C', S, K)
            out.append(h.amax(-1))
        return centroids, torch.cat(out, dim=1)


class FeaturePropagation(nn.Module):
    """Interpolate coarse features onto the finer level (3-NN inverse distance), concatenate
    the finer level's skip features, shared MLP."""

    def __init__(self, widths: Sequence[int]):
        super().__init__()
        self.mlp = shared_mlp(widths, dim=1)
        self.out_channels = widths[-1]

    def forward(self, xyz: torch.Tensor, known_xyz: torch.Tensor, skip: torch.Tensor | None,
                known_feats: torch.Tensor) -> torch.Tensor:
        h = three_interpolate(xyz, known_xyz, known_feats)
        if skip is not None:
            h = torch.cat([h, skip], dim=1)
        return self.mlp(h)
