"""The Vi-TacMan displacement-flow network: PointNet++ (MSG) segmentation layout, per-point
3-vector head.

Input: the scene's points (B, N, 3) in the camera frame, centred at their mean inside
`forward`; features per point from `in_features`: "mask" (the movable mask, 1 channel) and
"normals" (normals x mask, 3 channels). Output: flow (B, N, 3), metres in the input frame: the
head's output times `output_scale` (metres per unit; the configs use 0.01, so the head works in
centimetres, the flows' scale, and an optimiser step of lr moves the prediction by a fraction of
a millimetre, not of a metre), multiplied by the movable mask when `mask_output` (the configs'
choice: the target is zero off the part and the direction estimators read the flow on the part
only, so the head spends its capacity there; the weights are the same either way).

Module names (`sa1`..`sa4`, `fp4`..`fp1`, `mlp_out`) follow the published model. `official`
builds the layout of the authors' released PartFlowNet exactly (`conf/model/flownet_official.yaml`:
its FP widths, `mlps` names, a two-layer head whose last convolution has no bias, no dropout,
and the conventions of its pytorch3d ops, see `vitacman.models.pointnet2`), so that their
checkpoint loads (`load_flow_model(path, expect_name="flownet_official")`) and computes what
it was trained to.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import torch
from torch import nn

from vitacman.models.pointnet2 import (
    FeaturePropagation,
    PointwiseBatchNorm,
    PointwiseConv,
    SetAbstractionMSG,
)

FEATURE_CHANNELS = {"mask": 1, "normals": 3}


class Geometry(NamedTuple):
    """`FlowNet.geometry` of a batch of clouds: xyz, the centred coordinates of the input and
    of each level's centroids (5 tensors (B, N_l, 3)); sa, each set abstraction's (centroids,
    ball-query indices per radius); fp, each feature propagation's (3-NN indices, weights) or
    None, in the order fp4 .. fp1."""

    xyz: list[torch.Tensor]
    sa: list[tuple[torch.Tensor, list[torch.Tensor]]]
    fp: list[tuple[torch.Tensor, torch.Tensor] | None]

# The published sizes (conf/model/flownet.yaml): 4 MSG levels of N/4, N/16, N/64, N/256.
PAPER_SA = (
    {"npoint_ratio": 4, "radii": (0.05, 0.1), "nsamples": (16, 32),
     "mlps": ((16, 16, 32), (32, 32, 64))},
    {"npoint_ratio": 4, "radii": (0.1, 0.2), "nsamples": (16, 32),
     "mlps": ((64, 64, 128), (64, 96, 128))},
    {"npoint_ratio": 4, "radii": (0.2, 0.4), "nsamples": (16, 32),
     "mlps": ((128, 196, 256), (128, 196, 256))},
    {"npoint_ratio": 4, "radii": (0.4, 0.8), "nsamples": (16, 32),
     "mlps": ((256, 256, 512), (256, 384, 512))},
)
PAPER_FP = ((128, 128), (256, 256), (512, 512), (512, 512))  # output widths of fp1..fp4
PAPER_HEAD = (128,)


class FlowNet(nn.Module):
    def __init__(self, in_features: Sequence[str] = ("mask", "normals"),
                 sa: Sequence[Mapping] = PAPER_SA, fp: Sequence[Sequence[int]] = PAPER_FP,
                 head: Sequence[int] = PAPER_HEAD, dropout: float = 0.5,
                 output_scale: float = 1.0, mask_output: bool = False, official: bool = False):
        super().__init__()
        unknown = set(in_features) - set(FEATURE_CHANNELS)
        if unknown or len(sa) != 4 or len(fp) != 4:
            raise ValueError(
                f"FlowNet: in_features from {sorted(FEATURE_CHANNELS)} (got {list(in_features)}),"
                f" 4 sa and 4 fp levels (got {len(sa)}, {len(fp)})")
        self.in_features = tuple(in_features)
        self.output_scale, self.mask_output = float(output_scale), bool(mask_output)
        c_in = sum(FEATURE_CHANNELS[f] for f in self.in_features)
        channels = [c_in]
        for i, level in enumerate(sa, start=1):
            module = SetAbstractionMSG(level["npoint_ratio"], level["radii"], level["nsamples"],
                                       channels[-1], level["mlps"], official)
            self.add_module(f"sa{i}", module)
            channels.append(module.out_channels)
        c_up = channels[4]
        for i in (4, 3, 2, 1):  # fp4 merges sa4 into sa3's level, ..., fp1 onto the input
            module = FeaturePropagation([c_up + channels[i - 1], *fp[i - 1]], official)
            self.add_module(f"fp{i}", module)
            c_up = module.out_channels
        widths = [c_up, *head]
        layers: list[nn.Module] = []
        for a, b in zip(widths[:-1], widths[1:], strict=True):
            layers += [PointwiseConv(a, b, dim=1), PointwiseBatchNorm(b), nn.ReLU()]
        regularise = [] if official else [nn.Dropout(dropout)]
        self.mlp_out = nn.Sequential(*layers, *regularise,
                                     PointwiseConv(widths[-1], 3, dim=1, bias=not official))
        # start from the zero flow: flows are centimetres, a random head would predict metres
        nn.init.zeros_(self.mlp_out[-1].weight)
        if self.mlp_out[-1].bias is not None:
            nn.init.zeros_(self.mlp_out[-1].bias)

    def features(self, normals: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Per-point input features (B, N, C) from normals (B, N, 3) and mask (B, N)."""
        m = mask.to(normals.dtype)[..., None]
        parts = {"mask": m, "normals": normals * m}
        return torch.cat([parts[f] for f in self.in_features], dim=-1)

    def geometry(self, points: torch.Tensor) -> Geometry:
        """Everything of a forward pass that depends on the points (B, N, 3) alone: the
        centred levels' coordinates, each set abstraction's centroids and ball queries, each
        feature propagation's neighbours and weights. Nets of the same `geometry_key` fed the
        same clouds share it (`forward(..., geometry=)`): the parts of a view and the nets of a
        benchmark differ in their features only."""
        xyz = [points - points.mean(dim=1, keepdim=True)]
        sa = []
        for i in range(1, 5):
            centroids, groups = getattr(self, f"sa{i}").plan(xyz[-1])
            xyz.append(centroids)
            sa.append((centroids, groups))
        fp = [getattr(self, f"fp{i}").plan(xyz[i - 1], xyz[i]) for i in (4, 3, 2, 1)]
        return Geometry(xyz, sa, fp)

    @property
    def geometry_key(self) -> tuple:
        """Nets with equal keys compute equal geometries of the same points."""
        return tuple((m.npoint_ratio, tuple(m.radii), tuple(m.nsamples), m.official)
                     for m in (getattr(self, f"sa{i}") for i in range(1, 5)))

    def forward(self, points: torch.Tensor, normals: torch.Tensor,
                mask: torch.Tensor, geometry: Geometry | None = None) -> torch.Tensor:
        """points, normals (B, N, 3), mask (B, N) -> flow (B, N, 3); `geometry`:
        `self.geometry(points)` (or a net's of the same `geometry_key`), when already computed:
        the same flow, without its point operations."""
        g = geometry or self.geometry(points)
        feats = [self.features(normals, mask)]
        for i in range(1, 5):
            feats.append(getattr(self, f"sa{i}")(g.xyz[i - 1], feats[-1], g.sa[i - 1])[1])
        h = feats[4]
        for j, i in enumerate((4, 3, 2, 1)):
            h = getattr(self, f"fp{i}")(g.xyz[i - 1], g.xyz[i], feats[i - 1], h, g.fp[j])
        flow = self.output_scale * self.mlp_out(h)
        return flow * mask.to(flow.dtype)[..., None] if self.mask_output else flow


def build_flownet(cfg: Mapping) -> FlowNet:
    """A FlowNet from a model config's `net` node (plain dict)."""
    return FlowNet(in_features=cfg.get("in_features", ("mask", "normals")),
                   sa=cfg.get("sa", PAPER_SA), fp=cfg.get("fp", PAPER_FP),
                   head=cfg.get("head", PAPER_HEAD), dropout=cfg.get("dropout", 0.5),
                   output_scale=cfg.get("output_scale", 1.0),
                   mask_output=cfg.get("mask_output", False), official=cfg.get("official", False))
