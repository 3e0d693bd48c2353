"""PointNet++ building blocks in plain torch (no compiled extensions), batched over clouds.

Shapes: B clouds, N points, S sampled centroids, K neighbours, C feature channels. Coordinates
are (B, N, 3) in any metric frame; features are channels-last (B, N, C), so grouping is a row
gather and the shared MLPs are matrix products over the last axis. Ops follow the reference
CUDA kernels' semantics (Qi et al. 2017):

- `farthest_point_sample`: starts at point 0, then greedily the point farthest from the set.
- `ball_query`: the first K points (in index order) within `radius` of each centroid; slots
  left over repeat the first one found (a centroid is a point of the cloud, so one exists).
- `three_interpolate`: inverse-distance weights of the 3 nearest known points.

`official=True` on the set-abstraction and feature-propagation modules follows instead the
conventions of the authors' released PartFlowNet (pytorch3d ops), so that its weights compute
what they were trained to: grouped features before the relative coordinates, empty ball-query
slots as a zero point with zero features (pytorch3d pads with index -1), interpolation weights
1/d^2 (pytorch3d's `knn_points` returns squared distances), the skip features before the
interpolated ones, and the FP layers named `mlps`.

The shared MLPs keep the published module layout (1x1 `Conv2d`/`Conv1d` weights, batch norm,
ReLU, in an `nn.Sequential`), so released state dicts load unchanged; they run as matrix
products on channels-last tensors (`PointwiseConv`, `PointwiseBatchNorm`), and the first layer
of each set-abstraction scale is applied to the N points before grouping (it is linear:
W [p - c; f] = W [p; f] - W_xyz c), not to the S x K grouped copies.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn


def square_distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Squared distances (B, N, M) between a (B, N, 3) and b (B, M, 3); never negative.

    Always float32 or wider, also under autocast: radii of 5 cm need more than bf16/fp16.
    """
    dtype = torch.promote_types(torch.promote_types(a.dtype, b.dtype), torch.float32)
    with torch.autocast(a.device.type, enabled=False):
        a, b = a.to(dtype), b.to(dtype)
        d = torch.baddbmm((b * b).sum(-1)[:, None, :], a, b.transpose(1, 2), alpha=-2)
        d += (a * a).sum(-1, keepdim=True)
    return d.clamp_min_(0)


def gather_points(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """x (B, N, C) gathered at idx (B, ...) -> (B, ..., C) (one row lookup; its gradient is
    an index_add, not an accumulating index_put)."""
    B, N, C = x.shape
    offset = (torch.arange(B, device=x.device) * N).view(-1, *([1] * (idx.dim() - 1)))
    return x.reshape(B * N, C).index_select(0, (idx + offset).reshape(-1)).view(*idx.shape, C)


@torch.no_grad()
def farthest_point_sample(xyz: torch.Tensor, npoint: int) -> torch.Tensor:
    """Indices (B, npoint) of a farthest-point sampling of xyz (B, N, 3), starting at point 0.

    The loop runs over the npoint picks (inherently sequential); each step is batched over
    clouds and points, on coordinate planes (3, B, N) into preallocated buffers.
    """
    B, N, _ = xyz.shape
    if not 0 < npoint <= N:
        raise ValueError(f"farthest_point_sample: npoint must be in [1, {N}], got {npoint}")
    planes = xyz.permute(2, 0, 1).contiguous()  # (3, B, N)
    flat = planes.view(3, B * N)
    offset = torch.arange(B, device=xyz.device) * N
    nearest = torch.full((B, N), float("inf"), dtype=xyz.dtype, device=xyz.device)
    diff, d = torch.empty_like(planes), torch.empty_like(nearest)
    last = torch.zeros(B, dtype=torch.long, device=xyz.device)
    picks = [last]
    for _ in range(1, npoint):
        torch.sub(planes, flat[:, last + offset][:, :, None], out=diff)
        torch.sum(diff.square_(), 0, out=d)
        torch.minimum(nearest, d, out=nearest)
        last = nearest.argmax(-1)
        picks.append(last)
    return torch.stack(picks, 1)


@torch.no_grad()
def ball_query(xyz: torch.Tensor, centroids: torch.Tensor, radius: float, nsample: int,
               sqdist: torch.Tensor | None = None, pad_first: bool = True) -> torch.Tensor:
    """Indices (B, S, nsample) of the first nsample points of xyz (B, N, 3) within `radius` of
    each centroid (B, S, 3), padded with the first one (`pad_first=False`: with N, past the
    last point); `sqdist` (B, S, N) may be passed in to share it between radii.

    No sort: the running count of points inside (B, S, N) is non-decreasing along N, so the
    j-th point inside is where the count first reaches j (a binary search per slot)."""
    N = xyz.shape[1]
    if sqdist is None:
        sqdist = square_distance(centroids, xyz)
    count = (sqdist <= radius * radius).cumsum(-1, dtype=torch.int32)
    slots = torch.arange(1, nsample + 1, device=xyz.device, dtype=torch.int32)
    idx = torch.searchsorted(count, slots.expand(*count.shape[:2], nsample).contiguous())
    return torch.where(idx == N, idx[..., :1], idx) if pad_first else idx


def three_nn_weights(xyz: torch.Tensor, known_xyz: torch.Tensor, eps: float = 1e-8,
                     power: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    """Indices (B, N, 3) of the 3 (or M, if fewer) nearest of known_xyz (B, M, 3) to each of
    xyz (B, N, 3), and their normalised weights 1/(d^power + eps) (d Euclidean), (B, N, 3)."""
    if power not in (1, 2):
        raise ValueError(f"three_interpolate: power must be 1 or 2, got {power}")
    with torch.no_grad():
        d2, idx = square_distance(xyz, known_xyz).topk(min(3, known_xyz.shape[1]), dim=-1,
                                                       largest=False)
        w = 1.0 / ((d2.sqrt() if power == 1 else d2) + eps)
        return idx, w / w.sum(-1, keepdim=True)


def three_interpolate(xyz: torch.Tensor, known_xyz: torch.Tensor, known_feats: torch.Tensor,
                      eps: float = 1e-8, power: int = 1,
                      neighbours: tuple[torch.Tensor, torch.Tensor] | None = None
                      ) -> torch.Tensor:
    """Features (B, N, C) at xyz (B, N, 3), interpolated from known_feats (B, M, C) at
    known_xyz (B, M, 3) with weights 1/(d^power + eps) (d Euclidean) of the 3 (or M, if
    fewer) nearest; `neighbours`: their `three_nn_weights`, when already computed."""
    if power not in (1, 2):
        raise ValueError(f"three_interpolate: power must be 1 or 2, got {power}")
    if known_xyz.shape[1] == 1:
        return known_feats.expand(-1, xyz.shape[1], -1)
    idx, w = neighbours or three_nn_weights(xyz, known_xyz, eps, power)
    return (w.to(known_feats.dtype)[..., None] * gather_points(known_feats, idx)).sum(2)


class PointwiseConv(nn.Module):
    """A 1x1 convolution's weight (C_out, C_in, 1[, 1]) (and bias) applied as a matrix product
    over the last axis: (..., C_in) -> (..., C_out). Initialised and named as `nn.Conv2d` /
    `nn.Conv1d` (`weight`, `bias`), so the published state dicts load."""

    def __init__(self, c_in: int, c_out: int, dim: int = 2, bias: bool = False):
        super().__init__()
        conv = (nn.Conv2d if dim == 2 else nn.Conv1d)(c_in, c_out, 1, bias=bias)
        self.weight, self.bias = conv.weight, conv.bias

    @property
    def matrix(self) -> torch.Tensor:
        return self.weight.flatten(1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.linear(x, self.matrix, self.bias)


class PointwiseBatchNorm(nn.BatchNorm1d):
    """Batch norm of channels-last (..., C) features, statistics over every other axis (what
    `nn.BatchNorm2d` does on (B, C, S, K)); the same parameters and buffers."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return super().forward(x.reshape(-1, x.shape[-1])).view(x.shape)


def shared_mlp(widths: Sequence[int], dim: int = 2) -> nn.Sequential:
    """Pointwise layers + batch norm + ReLU over widths[0] -> ... -> widths[-1], on
    channels-last input; `dim` names the published weight layout (2: Conv2d, 1: Conv1d)."""
    layers: list[nn.Module] = []
    for c_in, c_out in zip(widths[:-1], widths[1:], strict=True):
        layers += [PointwiseConv(c_in, c_out, dim), PointwiseBatchNorm(c_out),
                   nn.ReLU()]
    return nn.Sequential(*layers)


class SetAbstractionMSG(nn.Module):
    """Multi-scale grouping set abstraction: FPS centroids, one ball query + shared MLP + max
    pool per radius, outputs concatenated. Relative coordinates (p - centroid) are always
    prepended to the grouped features ("use_xyz"); appended with `official` (see the module)."""

    def __init__(self, npoint_ratio: int, radii: Sequence[float], nsamples: Sequence[int],
                 in_channels: int, mlps: Sequence[Sequence[int]], official: bool = False):
        super().__init__()
        if not len(radii) == len(nsamples) == len(mlps):
            raise ValueError("SetAbstractionMSG: radii, nsamples and mlps need one entry per scale")
        self.npoint_ratio, self.radii, self.nsamples = npoint_ratio, list(radii), list(nsamples)
        self.official = bool(official)
        self.mlps = nn.ModuleList(shared_mlp([in_channels + 3, *widths]) for widths in mlps)
        self.out_channels = sum(widths[-1] for widths in mlps)

    def plan(self, xyz: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """What depends on the coordinates xyz (B, N, 3) alone: the centroids (B, S, 3) and
        each radius' ball-query indices (B, S, nsample)."""
        npoint = max(1, xyz.shape[1] // self.npoint_ratio)
        centroids = gather_points(xyz, farthest_point_sample(xyz, npoint))
        sqdist = square_distance(centroids, xyz)
        return centroids, [ball_query(xyz, centroids, radius, nsample, sqdist,
                                      pad_first=not self.official)
                           for radius, nsample in zip(self.radii, self.nsamples, strict=True)]

    def forward(self, xyz: torch.Tensor, feats: torch.Tensor | None,
                plan: tuple[torch.Tensor, list[torch.Tensor]] | None = None):
        """xyz (B, N, 3), feats (B, N, C) or None -> centroids (B, S, 3), feats (B, S, C');
        `plan`: `self.plan(xyz)`, when already computed (it depends on xyz alone)."""
        centroids, groups = plan or self.plan(xyz)
        dtype = torch.promote_types(xyz.dtype, torch.float32)
        parts = [xyz] if feats is None else [feats, xyz] if self.official else [xyz, feats]
        point_in = torch.cat(parts, dim=-1).to(dtype)
        if self.official:  # a zero point with zero features, at index N, for the empty slots
            point_in = F.pad(point_in, (0, 0, 0, 1))
        xyz_columns = slice(-3, None) if self.official else slice(0, 3)
        out = []
        for idx, mlp in zip(groups, self.mlps, strict=True):
            # float32 also under autocast: W p - W c must keep the centimetres of p - c
            with torch.autocast(xyz.device.type, enabled=False):
                first = mlp[0].matrix.to(point_in.dtype)  # (C1, 3 + C); xyz columns: p - c
                h = (gather_points(F.linear(point_in, first), idx)
                     - F.linear(centroids, first[:, xyz_columns])[:, :, None, :])  # (B,S,K,C1)
            out.append(mlp[1:](h).amax(2))
        return centroids, torch.cat(out, dim=-1)


class FeaturePropagation(nn.Module):
    """Interpolate coarse features onto the finer level (3-NN inverse distance), concatenate
    the finer level's skip features (before them with `official`, see the module), shared MLP
    (named `mlp`, or `mlps` with `official`)."""

    def __init__(self, widths: Sequence[int], official: bool = False):
        super().__init__()
        self.official = bool(official)
        self.add_module("mlps" if self.official else "mlp", shared_mlp(widths, dim=1))
        self.out_channels = widths[-1]

    def plan(self, xyz: torch.Tensor, known_xyz: torch.Tensor
             ) -> tuple[torch.Tensor, torch.Tensor] | None:
        """The interpolation's neighbours and weights (`three_nn_weights`): they depend on the
        coordinates alone. None where there is one known point (no neighbours to find)."""
        if known_xyz.shape[1] == 1:
            return None
        return three_nn_weights(xyz, known_xyz, power=2 if self.official else 1)

    def forward(self, xyz: torch.Tensor, known_xyz: torch.Tensor, skip: torch.Tensor | None,
                known_feats: torch.Tensor,
                plan: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:
        """xyz (B, N, 3), known_xyz (B, M, 3), skip (B, N, C_s) or None, known_feats (B, M, C)
        -> (B, N, C'); `plan`: `self.plan(xyz, known_xyz)`, when already computed."""
        h = three_interpolate(xyz, known_xyz, known_feats, power=2 if self.official else 1,
                              neighbours=plan)
        if skip is not None:
            h = torch.cat([skip, h] if self.official else [h, skip], dim=-1)
        return (self.mlps if self.official else self.mlp)(h)
