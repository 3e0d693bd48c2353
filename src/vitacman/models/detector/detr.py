"""DETR head: a transformer encoder over the backbone's patch tokens and a decoder of learned
queries, each query carrying a reference box (DAB-DETR style anchor, normalised cxcywh).

Every decoder layer predicts class logits and a box; the box is the layer's offset applied to
its reference in logit space, sigmoid(delta + logit(ref)). With `box_refine` (Deformable
DETR's iterative box refinement, the convergence aid chosen here) each layer's box becomes the
next layer's reference (gradient-detached) and each layer has its own box head; without it all
layers refine the same learned anchors. Outputs of all layers are returned for the auxiliary
losses.

With `query_selection` (two-stage Deformable DETR / DINO's mixed query selection, a second
convergence aid) the references are image-dependent from the first step: every encoder token
predicts class logits and a proposal box, sigmoid(delta + logit(anchor)), the anchor being its
patch cell's centre with the fixed size `proposal_size` (normalised); the `num_queries` tokens
of highest class score give the decoder's initial references (gradient-detached), while the
content queries stay learned; with `select_per_class` the `num_queries / C` best of each class
(many tokens of a large door would otherwise crowd out the one or two of its handle). The
proposals are returned for their own loss (Hungarian-matched or dense, see
`losses.SetCriterion`).

With `spatial_prior` (ViT-Adapter's spatial prior module, one level) a small conv stem on the
image adds features every `prior_stride` input pixels (`net.build_detector`'s default: half the
token stride; set it finer when the backbone sees a downsampled image), fused with the
upsampled encoder memory: the proposals come from this fine level (a 16-pixel patch is wider
than most handles) and the decoder attends to both levels (each with its own level embedding).
"""

from __future__ import annotations

import math

import torch
from torch import nn


def inverse_sigmoid(x: torch.Tensor, eps: float = 1e-5) -> torch.Tensor:
    x = x.clamp(eps, 1 - eps)
    return torch.log(x / (1 - x))


def sine_embedding(coords: torch.Tensor, dim: int, temperature: float = 10000.0) -> torch.Tensor:
    """(..., n) coordinates in [0, 1] -> (..., n * dim) sine/cosine features (dim even)."""
    freqs = temperature ** (2 * (torch.arange(dim // 2, device=coords.device) / dim))
    angles = coords[..., None] * (2 * math.pi) / freqs                    # (..., n, dim/2)
    return torch.cat([angles.sin(), angles.cos()], -1).flatten(-2)


def cell_boxes(h: int, w: int, device) -> torch.Tensor:
    """(h*w, 4) normalised cxcywh boxes of the cells of an (h, w) grid, row-major (the tokens'
    order): centre and size 1/w x 1/h."""
    ys = (torch.arange(h, device=device) + 0.5) / h
    xs = (torch.arange(w, device=device) + 0.5) / w
    cy, cx = (g.flatten() for g in torch.meshgrid(ys, xs, indexing="ij"))
    return torch.stack([cx, cy, torch.full_like(cx, 1 / w), torch.full_like(cx, 1 / h)], -1)


def cell_anchors(h: int, w: int, size: float, device) -> torch.Tensor:
    """(h*w, 4) normalised cxcywh boxes of the patch cells (row-major, the tokens' order):
    each centred on its cell, `size` wide and high."""
    cells = cell_boxes(h, w, device)
    cells[:, 2:] = size
    return cells


def grid_position(h: int, w: int, dim: int, device) -> torch.Tensor:
    """(h*w, dim) sine embedding of patch centres (y, x) normalised to [0, 1]."""
    ys = (torch.arange(h, device=device) + 0.5) / h
    xs = (torch.arange(w, device=device) + 0.5) / w
    yx = torch.stack(torch.meshgrid(ys, xs, indexing="ij"), -1).flatten(0, 1)
    return sine_embedding(yx, dim // 2)


class MLP(nn.Module):
    def __init__(self, dims: list[int]):
        super().__init__()
        pairs = zip(dims[:-1], dims[1:], strict=True)
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in pairs)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for i, layer in enumerate(self.layers):
            x = layer(x) if i == len(self.layers) - 1 else torch.relu(layer(x))
        return x


class EncoderLayer(nn.Module):
    def __init__(self, d: int, heads: int, ffn: int, dropout: float):
        super().__init__()
        self.attn = nn.MultiheadAttention(d, heads, dropout=dropout, batch_first=True)
        self.ffn = MLP([d, ffn, d])
        self.norm1, self.norm2 = nn.LayerNorm(d), nn.LayerNorm(d)

    def forward(self, x: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        q = x + pos
        x = self.norm1(x + self.attn(q, q, x, need_weights=False)[0])
        return self.norm2(x + self.ffn(x))


class DecoderLayer(nn.Module):
    def __init__(self, d: int, heads: int, ffn: int, dropout: float):
        super().__init__()
        self.self_attn = nn.MultiheadAttention(d, heads, dropout=dropout, batch_first=True)
        self.cross_attn = nn.MultiheadAttention(d, heads, dropout=dropout, batch_first=True)
        self.ffn = MLP([d, ffn, d])
        self.norm1, self.norm2, self.norm3 = nn.LayerNorm(d), nn.LayerNorm(d), nn.LayerNorm(d)

    def forward(self, tgt, query_pos, memory, memory_pos) -> torch.Tensor:
        q = tgt + query_pos
        tgt = self.norm1(tgt + self.self_attn(q, q, tgt, need_weights=False)[0])
        tgt = self.norm2(tgt + self.cross_attn(tgt + query_pos, memory + memory_pos, memory,
                                               need_weights=False)[0])
        return self.norm3(tgt + self.ffn(tgt))


def conv_block(c_in: int, c_out: int, stride: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False),
                         nn.GroupNorm(min(8, c_out), c_out), nn.ReLU(inplace=True))


class ResidualBlock(nn.Module):
    """x + conv(conv(x)), 3x3 convs with group norm, channels kept."""

    def __init__(self, channels: int):
        super().__init__()
        self.body = nn.Sequential(conv_block(channels, channels, 1),
                                  conv_block(channels, channels, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.body(x)


class SpatialPrior(nn.Module):
    """Fine features at `stride` pixels: a conv stem on the (normalised) images (B, 3, H, W),
    `blocks` residual blocks deep at its last stride, plus the bilinearly upsampled memory
    (B, h*w, d) of the (h, w) patch grid, mixed by a 3x3 conv -> (B, fh*fw, d) row-major and
    the fine grid (fh, fw) = (H, W) / stride."""

    def __init__(self, d_model: int, stride: int, width: int = 64, blocks: int = 0):
        super().__init__()
        n_down = int(math.log2(stride)) if stride > 0 else 0
        if stride < 4 or 2 ** n_down != stride:
            raise ValueError(f"spatial_prior needs a power-of-two stride >= 4, got {stride}")
        self.stride = stride
        chans = [3] + [max(width // 2 ** (n_down - 1 - i), 8) for i in range(n_down)]
        downs = (conv_block(a, b, 2) for a, b in zip(chans[:-1], chans[1:], strict=True))
        self.stem = nn.Sequential(*downs, *(ResidualBlock(chans[-1]) for _ in range(blocks)),
                                  nn.Conv2d(chans[-1], d_model, 1))
        self.mix = conv_block(d_model, d_model, 1)
        self.norm = nn.LayerNorm(d_model)

    def forward(self, images: torch.Tensor, memory: torch.Tensor, h: int,
                w: int) -> tuple[torch.Tensor, int, int]:
        if images.shape[-2] % self.stride or images.shape[-1] % self.stride:
            raise ValueError(f"spatial_prior: image {images.shape[-1]}x{images.shape[-2]} is "
                             f"not a multiple of its stride {self.stride}")
        coarse = memory.transpose(1, 2).reshape(memory.shape[0], -1, h, w)
        fine = self.stem(images)
        fine = fine + nn.functional.interpolate(coarse, size=fine.shape[-2:], mode="bilinear",
                                                align_corners=False)
        fine = fine + self.mix(fine)
        return self.norm(fine.flatten(2).transpose(1, 2)), *fine.shape[-2:]


class DETRHead(nn.Module):
    """tokens (B, h, w, in_dim) [, images (B, 3, H, W) with `spatial_prior`] -> {"logits":
    (L, B, Q, C), "boxes": (L, B, Q, 4) normalised cxcywh, "references": (B, Q, 4) the first
    layer's reference boxes}, L = decoder layers (the last is the prediction). With
    `query_selection` also the encoder proposals of the finest level's N tokens (N = h*w, or
    (H/prior_stride)*(W/prior_stride) with `spatial_prior`, H x W the images'): "enc_logits"
    (B, N, C), "enc_boxes" (B, N, 4), "enc_cells" (N, 4) the tokens' grid cells (cxcywh) and
    "enc_topk" (B, Q), the indices of the tokens whose proposals became the references."""

    def __init__(self, in_dim: int, num_classes: int = 2, d_model: int = 256, nhead: int = 8,
                 enc_layers: int = 1, dec_layers: int = 6, ffn_dim: int = 1024,
                 num_queries: int = 100, dropout: float = 0.0, box_refine: bool = True,
                 query_selection: bool = False, proposal_size: float = 0.1,
                 select_per_class: bool = False, spatial_prior: bool = False,
                 prior_width: int = 64, prior_blocks: int = 0, prior_stride: int = 8,
                 prior_prob: float = 0.01):
        super().__init__()
        if not 0 < proposal_size < 1:
            raise ValueError(f"head proposal_size {proposal_size} is not in (0, 1)")
        self.d_model, self.box_refine = d_model, box_refine
        self.num_queries, self.query_selection = num_queries, query_selection
        if select_per_class and num_queries % num_classes:
            raise ValueError(f"select_per_class needs num_queries ({num_queries}) divisible by "
                             f"the {num_classes} classes")
        self.select_per_class = select_per_class
        self.proposal_size = float(proposal_size)
        self.input_proj = nn.Sequential(nn.Linear(in_dim, d_model), nn.LayerNorm(d_model))
        self.encoder = nn.ModuleList(EncoderLayer(d_model, nhead, ffn_dim, dropout)
                                     for _ in range(enc_layers))
        self.decoder = nn.ModuleList(DecoderLayer(d_model, nhead, ffn_dim, dropout)
                                     for _ in range(dec_layers))
        self.query_content = nn.Embedding(num_queries, d_model)
        self.spatial_prior = (SpatialPrior(d_model, prior_stride, prior_width, prior_blocks)
                              if spatial_prior else None)
        self.level_embed = nn.Embedding(2, d_model) if spatial_prior else None
        if query_selection:
            self.enc_output = nn.Sequential(nn.Linear(d_model, d_model), nn.LayerNorm(d_model))
            self.enc_class_head = nn.Linear(d_model, num_classes)
            self.enc_box_head = MLP([d_model, d_model, d_model, 4])
        else:
            self.anchors = nn.Embedding(num_queries, 4)      # reference boxes, logit space
        self.query_pos = MLP([2 * d_model, d_model, d_model])  # sine(ref box) -> query pos
        n_box_heads = dec_layers if box_refine else 1
        self.class_heads = nn.ModuleList(nn.Linear(d_model, num_classes)
                                         for _ in range(dec_layers))
        self.box_heads = nn.ModuleList(MLP([d_model, d_model, d_model, 4])
                                       for _ in range(n_box_heads))
        self._init_weights(prior_prob)

    def _init_weights(self, prior_prob: float) -> None:
        with torch.no_grad():
            class_heads, box_heads = list(self.class_heads), list(self.box_heads)
            if self.query_selection:
                class_heads.append(self.enc_class_head)
                box_heads.append(self.enc_box_head)
            else:
                centres = torch.rand(self.num_queries, 2) * 0.9 + 0.05
                sizes = torch.full((self.num_queries, 2), 0.2)
                self.anchors.weight.copy_(inverse_sigmoid(torch.cat([centres, sizes], 1)))
            for head in class_heads:
                nn.init.constant_(head.bias, -math.log((1 - prior_prob) / prior_prob))
            for head in box_heads:
                nn.init.zeros_(head.layers[-1].weight)
                nn.init.zeros_(head.layers[-1].bias)

    def forward(self, tokens: torch.Tensor,
                images: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        b, h, w, _ = tokens.shape
        memory = self.input_proj(tokens.flatten(1, 2))
        memory_pos = grid_position(h, w, self.d_model, tokens.device).to(memory.dtype)[None]
        for layer in self.encoder:
            memory = layer(memory, memory_pos)
        finest = (memory, h, w)
        if self.spatial_prior is not None:
            if images is None:
                raise ValueError("a head with spatial_prior needs the images")
            finest = fine, fh, fw = self.spatial_prior(images, memory, h, w)
            fine_pos = grid_position(fh, fw, self.d_model, tokens.device).to(fine.dtype)
            levels = self.level_embed.weight.to(fine.dtype)
            memory = torch.cat([memory, fine], 1)
            memory_pos = torch.cat([memory_pos + levels[0], fine_pos[None] + levels[1]], 1)
        tgt = self.query_content.weight[None].expand(b, -1, -1)
        out = {}
        if self.query_selection:
            out = self.proposals(*finest)
            ref = out["enc_boxes"].gather(1, out["enc_topk"][..., None].expand(-1, -1, 4)).detach()
        else:
            ref = self.anchors.weight.sigmoid()[None].expand(b, -1, -1)
        out["references"] = ref
        logits, boxes = [], []
        for i, layer in enumerate(self.decoder):
            query_pos = self.query_pos(sine_embedding(ref, self.d_model // 2).to(tgt.dtype))
            tgt = layer(tgt, query_pos, memory, memory_pos)
            box = (self.box_heads[i if self.box_refine else 0](tgt)
                   + inverse_sigmoid(ref)).sigmoid()
            logits.append(self.class_heads[i](tgt))
            boxes.append(box)
            if self.box_refine:
                ref = box.detach()
        return {"logits": torch.stack(logits), "boxes": torch.stack(boxes), **out}

    def proposals(self, memory: torch.Tensor, h: int, w: int) -> dict[str, torch.Tensor]:
        """Encoder proposals of memory (B, h*w, d_model) on an (h, w) grid: "enc_logits"
        (B, h*w, C), "enc_boxes" (B, h*w, 4) normalised cxcywh, "enc_cells" (h*w, 4) the grid
        cells, "enc_topk" (B, Q) token indices of the highest class scores (max over classes),
        best first."""
        if h * w < self.num_queries:
            raise ValueError(f"query selection needs at least num_queries={self.num_queries} "
                             f"tokens, the image has {h}x{w}")
        x = self.enc_output(memory)
        anchors = cell_anchors(h, w, self.proposal_size, memory.device).to(memory.dtype)
        enc_logits = self.enc_class_head(x)
        enc_boxes = (self.enc_box_head(x) + inverse_sigmoid(anchors)).sigmoid()
        if self.select_per_class:
            per_class = enc_logits.topk(self.num_queries // enc_logits.shape[-1], dim=1).indices
            topk = per_class.transpose(1, 2).flatten(1)                 # class by class
        else:
            topk = enc_logits.max(-1).values.topk(self.num_queries, dim=1).indices
        return {"enc_logits": enc_logits, "enc_boxes": enc_boxes, "enc_topk": topk,
                "enc_cells": cell_boxes(h, w, memory.device).to(memory.dtype)}
