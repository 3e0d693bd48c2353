"""`detector=official`: the authors' released detector (`vitl16_detr.pth`), our implementation.

The module has exactly the state-dict layout of their model (the dinov3 repository's
`dinov3_vitl16_de` hub entry with `num_classes=2`: a DINOv3 ViT-L/16 backbone seen through 2x2
windows plus a global view, and a Plain-DETR head with a two-stage proposal stage, a post-norm
encoder and a decoder whose cross-attention carries a box-relative position bias), so their
files load into it by name; it is written from the specification in
`../shared/reference/official_detector_forward.md`, not from their code. `OfficialConfig()` is
their size; smaller configs (tests) keep every name and vary only widths and counts.

Frames: the network sees the image resized to `image_size` x `image_size` (aspect not kept);
boxes are absolute pixels of that frame, cxcywh inside the head, and come back xyxy in the
pixels of the caller's image. Labels: class 0 holdable, class 1 movable (ours: 1 and 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from vitacman.models.detector.box_ops import batched_nms
from vitacman.models.detector.vit import LayerScale, Mlp, RopeEmbedding, apply_rope
from vitacman.perception.detections import Detections

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
BOX_DELTA_CLAMP = abs(math.log(16 / 1000))  # the largest log-scale step of a box refinement


@dataclass(frozen=True)
class OfficialConfig:
    """Sizes of the released model (the defaults); tests shrink widths and counts."""

    embed_dim: int = 1024          # backbone ViT
    depth: int = 24
    heads: int = 16
    mlp_dim: int = 4096
    storage_tokens: int = 4
    patch: int = 16
    rope_base: float = 100.0
    windows: int = 2               # windows a side (WindowsWrapper)
    hidden: int = 768              # DETR head
    nheads: int = 8
    ffn: int = 2048
    encoder_layers: int = 6
    decoder_layers: int = 6
    queries: int = 3000            # query_embed rows (one-to-one + one-to-many)
    proposals: int = 1500          # queries at inference, and the post-processing top-k
    num_classes: int = 2
    rpe_hidden: int = 512
    min_box: float = 50.0          # anchor size at the finest proposal level
    image_size: int = 1024         # the network input (square)

    @property
    def layers_to_use(self) -> list[int]:
        return [m * self.depth // 4 - 1 for m in range(1, 5)]


# ------------------------------------------------------------------------------- backbone
class MaskedBiasLinear(nn.Linear):
    """qkv projection whose bias is multiplied by the persistent `bias_mask` (DINOv3 zeroes
    the key bias this way)."""

    def __init__(self, dim: int):
        super().__init__(dim, 3 * dim)
        mask = torch.ones(3 * dim)
        mask[dim:2 * dim] = 0.0
        self.register_buffer("bias_mask", mask)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.linear(x, self.weight, self.bias * self.bias_mask)


class Attention(nn.Module):
    def __init__(self, dim: int, heads: int):
        super().__init__()
        self.heads = heads
        self.qkv, self.proj = MaskedBiasLinear(dim), nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor, rope: tuple[torch.Tensor, torch.Tensor], prefix: int
                ) -> torch.Tensor:
        b, n, d = x.shape
        q, k, v = self.qkv(x).view(b, n, 3, self.heads, d // self.heads).permute(2, 0, 3, 1, 4)
        rope = tuple(t.to(q.dtype) for t in rope)
        out = F.scaled_dot_product_attention(apply_rope(q, rope, prefix),
                                             apply_rope(k, rope, prefix), v)
        return self.proj(out.transpose(1, 2).reshape(b, n, d))


class Block(nn.Module):
    def __init__(self, dim: int, heads: int, mlp_dim: int):
        super().__init__()
        self.norm1, self.attn = nn.LayerNorm(dim), Attention(dim, heads)
        self.ls1 = LayerScale(dim, 1.0)
        self.norm2, self.mlp, self.ls2 = nn.LayerNorm(dim), Mlp(dim, mlp_dim), LayerScale(dim, 1.0)

    def forward(self, x, rope, prefix):
        x = x + self.ls1(self.attn(self.norm1(x), rope, prefix))
        return x + self.ls2(self.mlp(self.norm2(x)))


class PatchEmbed(nn.Module):
    def __init__(self, patch: int, dim: int):
        super().__init__()
        self.proj = nn.Conv2d(3, dim, patch, patch)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return self.proj(image)


class VisionTransformer(nn.Module):
    """DINOv3's ViT: [cls, storage tokens, patches], RoPE on the patches' queries and keys."""

    def __init__(self, cfg: OfficialConfig):
        super().__init__()
        d = cfg.embed_dim
        self.cls_token = nn.Parameter(torch.zeros(1, 1, d))
        self.storage_tokens = nn.Parameter(torch.zeros(1, cfg.storage_tokens, d))
        self.mask_token = nn.Parameter(torch.zeros(1, d))  # training only; in the layout
        self.patch_embed = PatchEmbed(cfg.patch, d)
        self.rope_embed = RopeEmbedding(d // cfg.heads, cfg.rope_base)
        self.blocks = nn.ModuleList(Block(d, cfg.heads, cfg.mlp_dim) for _ in range(cfg.depth))
        self.norm = nn.LayerNorm(d)
        self.layers_to_use = cfg.layers_to_use

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        """image (B, 3, H, W) normalised -> (B, 4 D, H/16, W/16): the patch tokens of the four
        used blocks, each through the final norm, concatenated on channels."""
        patches = self.patch_embed(image)
        b, d, h, w = patches.shape
        prefix = 1 + self.storage_tokens.shape[1]
        x = torch.cat([self.cls_token.expand(b, -1, -1),
                       self.storage_tokens.expand(b, -1, -1),
                       patches.flatten(2).transpose(1, 2)], dim=1)
        rope = self.rope_embed(h, w)
        taken = []
        for i, block in enumerate(self.blocks):
            x = block(x, rope, prefix)
            if i in self.layers_to_use:
                taken.append(self.norm(x)[:, prefix:].transpose(1, 2).reshape(b, d, h, w))
        return torch.cat(taken, dim=1)


class DinoBackbone(nn.Module):
    def __init__(self, cfg: OfficialConfig):
        super().__init__()
        self.backbone = VisionTransformer(cfg)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return self.backbone(image)


def resize(image: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Bilinear, antialiased, align_corners False (torchvision's default resize)."""
    return F.interpolate(image, size=size, mode="bilinear", align_corners=False, antialias=True)


class WindowsWrapper(nn.Module):
    """The backbone on `windows` x `windows` crops and on the whole image resized to one
    crop's size; features [global (upsampled), windows (stitched)] on channels."""

    def __init__(self, cfg: OfficialConfig):
        super().__init__()
        self._backbone = DinoBackbone(cfg)
        self.n, self.patch = cfg.windows, cfg.patch

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        _, _, height, width = image.shape
        hw = math.ceil((height // self.n) / self.patch) * self.patch
        ww = math.ceil((width // self.n) / self.patch) * self.patch
        rows = [(r * hw, height if r == self.n - 1 else (r + 1) * hw) for r in range(self.n)]
        cols = [(c * ww, width if c == self.n - 1 else (c + 1) * ww) for c in range(self.n)]
        stitched = torch.cat([torch.cat([self._backbone(image[:, :, y0:y1, x0:x1])
                                         for x0, x1 in cols], dim=3) for y0, y1 in rows], dim=2)
        whole = self._backbone(resize(image, (hw, ww)))
        whole = F.interpolate(whole, size=stitched.shape[-2:], mode="bilinear",
                              align_corners=False)
        return torch.cat([whole, stitched], dim=1)


def sine_features(values: torch.Tensor, features: int, temperature: float = 10000.0
                  ) -> torch.Tensor:
    """values (...) -> (..., features): [sin(v / t_0), cos(v / t_0), sin(v / t_1), ...] with
    t_k = temperature^(2k / features)."""
    k = torch.arange(features // 2, dtype=torch.float32, device=values.device)
    t = temperature ** (2 * k / features)
    angles = values.float()[..., None] / t
    return torch.stack([angles.sin(), angles.cos()], dim=-1).flatten(-2)


class SinePositionEncoding(nn.Module):
    """DETR's normalised sine encoding of an h x w grid: (h w, 2 F), y channels then x."""

    def __init__(self, features: int):
        super().__init__()
        self.features = features

    def forward(self, h: int, w: int, device=None) -> torch.Tensor:
        y = (torch.arange(h, dtype=torch.float32, device=device) + 0.5) / (h + 1e-6) * 2 * math.pi
        x = (torch.arange(w, dtype=torch.float32, device=device) + 0.5) / (w + 1e-6) * 2 * math.pi
        ys, xs = torch.meshgrid(y, x, indexing="ij")
        return torch.cat([sine_features(ys.flatten(), self.features),
                          sine_features(xs.flatten(), self.features)], dim=-1)


# ------------------------------------------------------------------------------ DETR head
class HeadMlp(nn.Module):
    def __init__(self, dim: int, out: int, layers: int = 3):
        super().__init__()
        self.layers = nn.ModuleList(nn.Linear(dim, dim if i < layers - 1 else out)
                                    for i in range(layers))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for i, layer in enumerate(self.layers):
            x = layer(x) if i == len(self.layers) - 1 else F.relu(layer(x))
        return x


class EncoderLayer(nn.Module):
    """Post-norm DETR encoder layer: position on queries and keys."""

    def __init__(self, d: int, heads: int, ffn: int):
        super().__init__()
        self.self_attn = nn.MultiheadAttention(d, heads, batch_first=True)
        self.linear1, self.dropout, self.linear2 = nn.Linear(d, ffn), nn.Dropout(0.1), \
            nn.Linear(ffn, d)
        self.norm1, self.norm2 = nn.LayerNorm(d), nn.LayerNorm(d)
        self.dropout1, self.dropout2 = nn.Dropout(0.1), nn.Dropout(0.1)

    def forward(self, s: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        q = s + pos
        s = self.norm1(s + self.dropout1(self.self_attn(q, q, s, need_weights=False)[0]))
        return self.norm2(s + self.dropout2(self.linear2(self.dropout(F.relu(self.linear1(s))))))


class Encoder(nn.Module):
    def __init__(self, cfg: OfficialConfig):
        super().__init__()
        self.layers = nn.ModuleList(EncoderLayer(cfg.hidden, cfg.nheads, cfg.ffn)
                                    for _ in range(cfg.encoder_layers))

    def forward(self, s, pos):
        for layer in self.layers:
            s = layer(s, pos)
        return s


class GlobalCrossAttention(nn.Module):
    """Cross-attention with a box-relative bias: for query box (x1, y1, x2, y2) and key cell
    (i, j) at stride `stride`, bias = cpb_mlp2(y1 - py_i, y2 - py_i) + cpb_mlp1(x1 - px_j,
    x2 - px_j) per head (raw pixel offsets)."""

    def __init__(self, d: int, heads: int, rpe_hidden: int, stride: int):
        super().__init__()
        self.heads, self.stride = heads, stride
        self.cpb_mlp1 = nn.Sequential(nn.Linear(2, rpe_hidden), nn.ReLU(inplace=True),
                                      nn.Linear(rpe_hidden, heads, bias=False))
        self.cpb_mlp2 = nn.Sequential(nn.Linear(2, rpe_hidden), nn.ReLU(inplace=True),
                                      nn.Linear(rpe_hidden, heads, bias=False))
        self.q, self.k, self.v = nn.Linear(d, d), nn.Linear(d, d), nn.Linear(d, d)
        self.attn_drop, self.proj, self.proj_drop = nn.Dropout(0.0), nn.Linear(d, d), \
            nn.Dropout(0.0)
        self.softmax = nn.Softmax(dim=-1)

    def forward(self, query, key, value, boxes, grid: tuple[int, int]) -> torch.Tensor:
        b, nq, d = query.shape
        h, w = grid
        hd = d // self.heads
        q = self.q(query).view(b, nq, self.heads, hd).transpose(1, 2)
        k = self.k(key).view(b, -1, self.heads, hd).transpose(1, 2)
        v = self.v(value).view(b, -1, self.heads, hd).transpose(1, 2)
        cx, cy, bw, bh = boxes.unbind(-1)
        edges_x = torch.stack([cx - bw / 2, cx + bw / 2], dim=-1)            # (b, nq, 2)
        edges_y = torch.stack([cy - bh / 2, cy + bh / 2], dim=-1)
        px = (torch.arange(w, device=query.device, dtype=query.dtype) + 0.5) * self.stride
        py = (torch.arange(h, device=query.device, dtype=query.dtype) + 0.5) * self.stride
        rx = self.cpb_mlp1(edges_x[:, :, None, :] - px[:, None])             # (b, nq, w, H)
        ry = self.cpb_mlp2(edges_y[:, :, None, :] - py[:, None])             # (b, nq, h, H)
        bias = (ry[:, :, :, None, :] + rx[:, :, None, :, :]).flatten(2, 3)   # (b, nq, hw, H)
        logits = (q @ k.transpose(-2, -1)) * hd ** -0.5 + bias.permute(0, 3, 1, 2)
        out = self.attn_drop(self.softmax(logits)) @ v
        return self.proj_drop(self.proj(out.transpose(1, 2).reshape(b, nq, d)))


class GlobalDecoderLayer(nn.Module):
    """Pre-norm: norm2 -> self-attention, norm1 -> cross-attention, norm3 -> FFN."""

    def __init__(self, cfg: OfficialConfig, stride: int):
        super().__init__()
        d = cfg.hidden
        self.cross_attn = GlobalCrossAttention(d, cfg.nheads, cfg.rpe_hidden, stride)
        self.dropout1, self.norm1 = nn.Dropout(0.0), nn.LayerNorm(d)
        self.self_attn = nn.MultiheadAttention(d, cfg.nheads, batch_first=True)
        self.dropout2, self.norm2 = nn.Dropout(0.0), nn.LayerNorm(d)
        self.linear1, self.dropout3 = nn.Linear(d, cfg.ffn), nn.Dropout(0.0)
        self.linear2, self.dropout4, self.norm3 = nn.Linear(cfg.ffn, d), nn.Dropout(0.0), \
            nn.LayerNorm(d)

    def forward(self, tgt, query_pos, memory, memory_pos, boxes, grid):
        y = self.norm2(tgt)
        tgt = tgt + self.dropout2(self.self_attn(y + query_pos, y + query_pos, y,
                                                 need_weights=False)[0])
        y = self.norm1(tgt)
        tgt = tgt + self.dropout1(self.cross_attn(y + query_pos, memory + memory_pos, memory,
                                                  boxes, grid))
        y = self.norm3(tgt)
        return tgt + self.dropout4(self.linear2(self.dropout3(F.relu(self.linear1(y)))))


class GlobalDecoder(nn.Module):
    def __init__(self, cfg: OfficialConfig, class_embed: nn.ModuleList,
                 bbox_embed: nn.ModuleList):
        super().__init__()
        self.layers = nn.ModuleList(GlobalDecoderLayer(cfg, cfg.patch)
                                    for _ in range(cfg.decoder_layers))
        self.final_layer_norm = nn.LayerNorm(cfg.hidden)
        self.bbox_embed, self.class_embed = bbox_embed, class_embed  # the detector's (tied)

    def forward(self, tgt, query_pos, memory, memory_pos, ref, grid, size: float):
        """The last layer's (logits, boxes): each layer's final-norm output refines the
        boxes; the next layer gets the un-normalised stream."""
        for index, layer in enumerate(self.layers):
            tgt = layer(tgt, query_pos, memory, memory_pos, ref, grid)
            out = self.final_layer_norm(tgt)
            ref = delta_to_box(ref, self.bbox_embed[index](out), (size, size))
        return self.class_embed[len(self.layers) - 1](out), ref


def delta_to_box(boxes: torch.Tensor, deltas: torch.Tensor, size: tuple[float, float]
                 ) -> torch.Tensor:
    """Refined cxcywh pixel boxes: centre moved by (dx w, dy h), sides scaled by
    exp(clamped dw, dh), clipped to the image (width, height) `size`."""
    cx, cy, w, h = boxes.unbind(-1)
    dx, dy, dw, dh = deltas.unbind(-1)
    gcx, gcy = cx + w * dx, cy + h * dy
    gw = w * dw.clamp(-BOX_DELTA_CLAMP, BOX_DELTA_CLAMP).exp()
    gh = h * dh.clamp(-BOX_DELTA_CLAMP, BOX_DELTA_CLAMP).exp()
    x1, x2 = (gcx - gw / 2).clamp(0, size[0]), (gcx + gw / 2).clamp(0, size[0])
    y1, y2 = (gcy - gh / 2).clamp(0, size[1]), (gcy + gh / 2).clamp(0, size[1])
    return torch.stack([(x1 + x2) / 2, (y1 + y2) / 2, x2 - x1, y2 - y1], dim=-1)


def proposal_anchors(grid: tuple[int, int], patch: int, min_box: float, levels: int = 4
                     ) -> tuple[torch.Tensor, torch.Tensor, float]:
    """Anchors (L, 4) cxcywh pixels of the proposal levels at strides patch/2, patch, 2 patch,
    ... over a feature `grid` at stride `patch` (cell centres, side min_box 2^level), row-major
    per level; valid (L,): all four values strictly inside (1 %, 99 %) of the image side;
    invalid anchors set to the side. Returns (anchors, valid, side)."""
    h, w = grid
    side = float(h * patch)  # rows of the finest level times its stride
    anchors = []
    for level in range(levels):
        stride = patch * 2.0 ** (level - 1)
        gh, gw = int(h * 2.0 ** (1 - level)), int(w * 2.0 ** (1 - level))
        ys, xs = torch.meshgrid((torch.arange(gh) + 0.5) * stride,
                                (torch.arange(gw) + 0.5) * stride, indexing="ij")
        size = torch.full_like(xs, min_box * 2.0 ** level)
        anchors.append(torch.stack([xs, ys, size, size], dim=-1).flatten(0, 1))
    anchors = torch.cat(anchors)
    valid = ((anchors > 0.01 * side) & (anchors < 0.99 * side)).all(-1)
    return torch.where(valid[:, None], anchors, torch.full_like(anchors, side)), valid, side


class LayerNorm2D(nn.Module):
    def __init__(self, channels: int):
        super().__init__()
        self.ln = nn.LayerNorm(channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.ln(x.permute(0, 2, 3, 1)).permute(0, 3, 1, 2)


class Transformer(nn.Module):
    """Encoder, two-stage proposals at strides 8/16/32/64, decoder with box refinement."""

    def __init__(self, cfg: OfficialConfig, class_embed, bbox_embed):
        super().__init__()
        d = cfg.hidden
        self.cfg = cfg
        self.level_embed = nn.Parameter(torch.zeros(1, d))
        self.decoder = GlobalDecoder(cfg, class_embed, bbox_embed)
        self.enc_output, self.enc_output_norm = nn.Linear(d, d), nn.LayerNorm(d)
        self.pos_trans, self.pos_trans_norm = nn.Linear(2 * d, 2 * d), nn.LayerNorm(2 * d)
        self.enc_output_proj = nn.ModuleList([
            nn.Sequential(nn.ConvTranspose2d(d, d, 2, 2)), nn.Identity(),
            nn.Sequential(nn.Conv2d(d, d, 2, 2)),
            nn.Sequential(nn.Conv2d(d, d, 2, 2), LayerNorm2D(d), nn.GELU(),
                          nn.Conv2d(d, d, 2, 2))])
        self.encoder = Encoder(cfg)

    def proposals(self, memory: torch.Tensor, grid: tuple[int, int]):
        """(features (B, L, d), anchors (L, 4), image side) of the proposal pyramid; invalid
        anchors set to the image side, their features 0 (`proposal_anchors`)."""
        b, _, d = memory.shape
        maps = memory.transpose(1, 2).reshape(b, d, *grid)
        feats = torch.cat([proj(maps).flatten(2).transpose(1, 2)
                           for proj in self.enc_output_proj], dim=1)
        anchors, valid, size = proposal_anchors(grid, self.cfg.patch, self.cfg.min_box,
                                                len(self.enc_output_proj))
        anchors = anchors.to(memory)
        valid = valid.to(memory.device)
        return feats * valid[None, :, None], anchors, size

    def forward(self, src: torch.Tensor, pos: torch.Tensor, query_embed: torch.Tensor,
                grid: tuple[int, int]):
        """src, pos (B, hw, d) -> (logits (B, Q, C), boxes (B, Q, 4) cxcywh pixels) of the
        last decoder layer."""
        cfg, decoder = self.cfg, self.decoder
        memory = self.encoder(src, pos)
        feats, anchors, size = self.proposals(memory, grid)
        e = self.enc_output_norm(self.enc_output(feats))
        head = cfg.decoder_layers  # the proposal heads: the last copies
        logits = decoder.class_embed[head](e)
        boxes = delta_to_box(anchors.expand_as(feats[..., :4]), decoder.bbox_embed[head](e),
                             (size, size))
        top = torch.topk(logits[..., 0], cfg.proposals, dim=1).indices
        ref = torch.gather(boxes, 1, top[..., None].expand(-1, -1, 4))
        embedded = sine_features(ref * 2 * math.pi, cfg.hidden // 2).flatten(-2)
        query_pos = self.pos_trans_norm(self.pos_trans(embedded))[..., :cfg.hidden]
        tgt = query_embed[:cfg.proposals].expand(src.shape[0], -1, -1)
        return decoder(tgt, query_pos, memory, pos, ref, grid, size)


class PlainDetr(nn.Module):
    def __init__(self, cfg: OfficialConfig):
        super().__init__()
        heads = cfg.decoder_layers + 1  # one per decoder layer, and the proposal stage's
        class_embed = nn.ModuleList(nn.Linear(cfg.hidden, cfg.num_classes) for _ in range(heads))
        bbox_embed = nn.ModuleList(HeadMlp(cfg.hidden, 4) for _ in range(heads))
        self.transformer = Transformer(cfg, class_embed, bbox_embed)
        self.class_embed, self.bbox_embed = class_embed, bbox_embed
        self.query_embed = nn.Embedding(cfg.queries, cfg.hidden)
        self.input_proj = nn.ModuleList([nn.Sequential(
            nn.Conv2d(8 * cfg.embed_dim, cfg.hidden, 1), nn.GroupNorm(32, cfg.hidden))])
        self.backbone = nn.ModuleList([WindowsWrapper(cfg),
                                       nn.ModuleList([SinePositionEncoding(cfg.hidden // 2)])])

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        features = self.backbone[0](image)
        src = self.input_proj[0](features)
        h, w = src.shape[-2:]
        pos = self.backbone[1][0](h, w, src.device).to(src.dtype) + self.transformer.level_embed
        return self.transformer(src.flatten(2).transpose(1, 2), pos[None],
                                self.query_embed.weight, (h, w))


class OfficialDetector(nn.Module):
    """The released model's wrapper (`DetectorWithProcessor`): keys `detector.*`."""

    def __init__(self, cfg: OfficialConfig | None = None):
        super().__init__()
        self.cfg = cfg or OfficialConfig()
        self.detector = PlainDetr(self.cfg)

    @property
    def vit(self) -> VisionTransformer:
        return self.detector.backbone[0]._backbone.backbone

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """image (B, 3, S, S) normalised -> logits (B, Q, C), boxes (B, Q, 4) cxcywh pixels."""
        return self.detector(image)


def to_network_input(rgb: np.ndarray, size: int) -> torch.Tensor:
    """(H, W, 3) uint8 RGB -> (1, 3, size, size): [0, 1], antialiased bilinear resize (aspect
    not kept), ImageNet mean and std."""
    image = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1)[None].float() / 255.0
    image = resize(image, (size, size))
    mean = torch.tensor(IMAGENET_MEAN)[:, None, None]
    return (image - mean) / torch.tensor(IMAGENET_STD)[:, None, None]


class OfficialPredictor:
    """`predict(rgb) -> Detections` as the authors' demo post-processes: the top `proposals`
    (query, class) sigmoid scores, those >= `score_threshold`, NMS per class at `nms_iou`,
    boxes rescaled to the image and rounded to whole pixels."""

    def __init__(self, model: OfficialDetector, device: str | torch.device = "cpu",
                 score_threshold: float = 0.1, nms_iou: float = 0.8):
        self.model = model.eval().to(device)
        self.device, self.score_threshold, self.nms_iou = device, score_threshold, nms_iou

    @torch.no_grad()
    def predict(self, rgb: np.ndarray) -> Detections:
        height, width = rgb.shape[:2]
        size = self.model.cfg.image_size
        logits, boxes = self.model(to_network_input(rgb, size).to(self.device))
        logits, boxes = logits[0].float().cpu(), boxes[0].float().cpu()
        scores = logits.sigmoid().flatten()
        top = torch.topk(scores, min(self.model.cfg.proposals, scores.numel())).indices
        n_classes = logits.shape[-1]
        query, labels = top // n_classes, top % n_classes
        cx, cy, w, h = boxes[query].unbind(-1)
        xyxy = torch.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], -1).clamp(0, size)
        scores = scores[top]
        keep = scores >= self.score_threshold
        xyxy, labels, scores = xyxy[keep], labels[keep], scores[keep]
        kept = batched_nms(xyxy, scores, labels, self.nms_iou)
        scale = np.array([width, height, width, height], np.float64) / size
        pixels = np.round(xyxy[kept].double().numpy() * scale)
        pixels = np.clip(pixels, 0, [width - 1, height - 1, width - 1, height - 1])
        return Detections(pixels.astype(np.float32), labels[kept].numpy().astype(np.int64) + 1,
                          scores[kept].numpy().astype(np.float32), (int(height), int(width)))


def load_official_detector(detr_file: str | Path, backbone_file: str | Path | None,
                           cfg: OfficialConfig | None = None) -> OfficialDetector:
    """Their two files, as their README loads them: the DINOv3 backbone file into the ViT
    (every name, exactly), then `vitl16_detr.pth` (a flat dict of `detector.*` keys) into
    the wrapper, which must fill every other tensor. ValueError naming the first key that is
    missing, unexpected or of another shape (their strict=False would hide it)."""
    from vitacman.models.checkpoints import check_state, load_checkpoint_file

    model = OfficialDetector(cfg)
    state = model.state_dict()
    vit_prefix = "detector.backbone.0._backbone.backbone."
    if backbone_file is not None:
        vit_state = load_checkpoint_file(backbone_file)
        check_state(model.vit, vit_state, backbone_file, "the DINOv3 ViT-L/16 backbone")
        model.vit.load_state_dict(vit_state)
    detr = load_checkpoint_file(detr_file)
    extra = [k for k in detr if k not in state]
    if extra:
        raise ValueError(f"{detr_file}: unexpected key {extra[0]!r} ({len(extra)} unexpected; "
                         "the file must hold the wrapper's `detector.*` keys)")
    filled = set(detr) | ({k for k in state if k.startswith(vit_prefix)}
                          if backbone_file is not None else set())
    missing = [k for k in state if k not in filled]
    if missing:
        raise ValueError(f"{detr_file}: missing {missing[0]!r} ({len(missing)} tensors missing"
                         + ("" if backbone_file is not None else
                            "; pass the backbone file too") + ")")
    shapes = [k for k in detr if tuple(detr[k].shape) != tuple(state[k].shape)]
    if shapes:
        k = shapes[0]
        raise ValueError(f"{detr_file}: {k} is {tuple(detr[k].shape)} in the file, "
                         f"{tuple(state[k].shape)} in the model")
    model.load_state_dict(detr, strict=False)
    return model.eval()
