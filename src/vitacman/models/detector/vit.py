"""A Vision Transformer with the DINOv2 / DINOv3 architecture, in plain torch.

Tokens: [cls, R register ("storage") tokens, h*w patch tokens] (patch size p, image (H, W),
h = H/p, w = W/p). Position: DINOv3's axial 2D RoPE on the patch tokens' queries and keys
(`position="rope"`: coordinates in [-1, 1] per axis, periods base^(2i/(d/2)), i < d/4,
d = head dim), or DINOv2's learned embedding of cls + a reference patch grid, resized bicubically
to (h, w) (`position="learned"`). Blocks are pre-norm with layer scale; the MLP is GELU (`mlp`,
fc1/fc2) or SwiGLU (`swiglu`, w1/w2/w3). Parameter names follow the official DINOv3 layout, so
its checkpoints load with few renames (`pretrained.py`).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

SIZES = {  # (embed_dim, depth, num_heads) of the published sizes
    "small": (384, 12, 6), "base": (768, 12, 12), "large": (1024, 24, 16),
}


class LayerScale(nn.Module):
    def __init__(self, dim: int, init: float):
        super().__init__()
        self.gamma = nn.Parameter(torch.full((dim,), float(init)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.gamma


class Mlp(nn.Module):
    def __init__(self, dim: int, hidden: int):
        super().__init__()
        self.fc1, self.fc2 = nn.Linear(dim, hidden), nn.Linear(hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(F.gelu(self.fc1(x)))


class SwiGLU(nn.Module):
    """DINOv3's SwiGLU FFN: w3(silu(w1 x) * w2 x), hidden 2/3 of the MLP's, rounded up to 8."""

    def __init__(self, dim: int, hidden: int, align: int = 8):
        super().__init__()
        hidden = int(hidden * 2 / 3)
        hidden += -hidden % align
        self.w1, self.w2 = nn.Linear(dim, hidden), nn.Linear(dim, hidden)
        self.w3 = nn.Linear(hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.w3(F.silu(self.w1(x)) * self.w2(x))


def rope_rotate_half(x: torch.Tensor) -> torch.Tensor:
    x1, x2 = x.chunk(2, dim=-1)
    return torch.cat([-x2, x1], dim=-1)


def apply_rope(x: torch.Tensor, rope: tuple[torch.Tensor, torch.Tensor],
               prefix: int) -> torch.Tensor:
    """Rotate the patch tokens of (B, heads, N, d) queries or keys; the first `prefix`
    tokens (cls, registers) are left as they are."""
    sin, cos = rope
    patches = x[..., prefix:, :]
    return torch.cat([x[..., :prefix, :], patches * cos + rope_rotate_half(patches) * sin], -2)


class RopeEmbedding(nn.Module):
    """Axial 2D RoPE without learned weights: sin, cos (h*w, d) for a (h, w) patch grid."""

    def __init__(self, head_dim: int, base: float = 100.0):
        super().__init__()
        if head_dim % 4:
            raise ValueError(f"RoPE needs a head dim divisible by 4, got {head_dim}")
        exponents = 2 * torch.arange(head_dim // 4, dtype=torch.float32) / (head_dim // 2)
        self.register_buffer("periods", base ** exponents, persistent=True)

    def forward(self, h: int, w: int) -> tuple[torch.Tensor, torch.Tensor]:
        dev = self.periods.device
        ys = torch.arange(0.5, h, device=dev) / h
        xs = torch.arange(0.5, w, device=dev) / w
        coords = torch.stack(torch.meshgrid(ys, xs, indexing="ij"), -1).flatten(0, 1) * 2 - 1
        angles = 2 * math.pi * coords[:, :, None] / self.periods[None, None, :]  # (hw, 2, d/4)
        angles = angles.flatten(1, 2).tile(2)                                     # (hw, d)
        return torch.sin(angles), torch.cos(angles)


class Attention(nn.Module):
    def __init__(self, dim: int, num_heads: int, qkv_bias: bool = True):
        super().__init__()
        self.num_heads = num_heads
        self.qkv = nn.Linear(dim, 3 * dim, bias=qkv_bias)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor, rope: tuple[torch.Tensor, torch.Tensor] | None,
                prefix: int) -> torch.Tensor:
        b, n, d = x.shape
        q, k, v = self.qkv(x).reshape(b, n, 3, self.num_heads, d // self.num_heads) \
            .permute(2, 0, 3, 1, 4)                                            # (B, heads, N, hd)
        if rope is not None:
            q, k = apply_rope(q, rope, prefix), apply_rope(k, rope, prefix)
        out = F.scaled_dot_product_attention(q, k, v)
        return self.proj(out.transpose(1, 2).reshape(b, n, d))


class Block(nn.Module):
    def __init__(self, dim: int, num_heads: int, ffn_ratio: float, ffn: str,
                 layerscale_init: float, qkv_bias: bool, norm_eps: float, drop_path: float):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=norm_eps)
        self.attn = Attention(dim, num_heads, qkv_bias)
        self.ls1 = LayerScale(dim, layerscale_init)
        self.norm2 = nn.LayerNorm(dim, eps=norm_eps)
        hidden = int(dim * ffn_ratio)
        if ffn not in ("mlp", "swiglu"):
            raise ValueError(f"backbone ffn must be 'mlp' or 'swiglu', got {ffn!r}")
        self.mlp = Mlp(dim, hidden) if ffn == "mlp" else SwiGLU(dim, hidden)
        self.ls2 = LayerScale(dim, layerscale_init)
        self.drop_path = drop_path

    def _drop(self, x: torch.Tensor) -> torch.Tensor:
        """Stochastic depth: drop the whole residual of random samples while training."""
        if not self.training or self.drop_path == 0:
            return x
        keep = torch.rand(x.shape[0], 1, 1, device=x.device) >= self.drop_path
        return x * keep / (1 - self.drop_path)

    def forward(self, x, rope, prefix: int) -> torch.Tensor:
        x = x + self._drop(self.ls1(self.attn(self.norm1(x), rope, prefix)))
        return x + self._drop(self.ls2(self.mlp(self.norm2(x))))


class PatchEmbed(nn.Module):
    def __init__(self, patch_size: int, in_chans: int, dim: int):
        super().__init__()
        self.proj = nn.Conv2d(in_chans, dim, kernel_size=patch_size, stride=patch_size)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.proj(x)


class ViT(nn.Module):
    """images (B, 3, H, W), normalised -> patch features (B, h, w, embed_dim) after the
    final norm. H and W must be multiples of `patch_size`."""

    def __init__(self, embed_dim: int = 384, depth: int = 12, num_heads: int = 6,
                 patch_size: int = 16, ffn_ratio: float = 4.0, ffn: str = "mlp",
                 n_storage_tokens: int = 4, layerscale_init: float = 1e-5,
                 position: str = "rope", rope_base: float = 100.0,
                 pos_grid: tuple[int, int] = (14, 14), qkv_bias: bool = True,
                 norm_eps: float = 1e-5, drop_path: float = 0.0, in_chans: int = 3):
        super().__init__()
        if embed_dim % num_heads:
            raise ValueError(f"embed_dim {embed_dim} is not a multiple of num_heads {num_heads}")
        if position not in ("rope", "learned"):
            raise ValueError(f"backbone position must be 'rope' or 'learned', got {position!r}")
        self.embed_dim, self.patch_size, self.position = embed_dim, patch_size, position
        self.n_storage_tokens = n_storage_tokens
        self.patch_embed = PatchEmbed(patch_size, in_chans, embed_dim)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, embed_dim))
        self.storage_tokens = nn.Parameter(torch.zeros(1, n_storage_tokens, embed_dim))
        if position == "rope":
            self.rope_embed = RopeEmbedding(embed_dim // num_heads, rope_base)
        else:
            self.pos_grid = tuple(int(g) for g in pos_grid)
            self.pos_embed = nn.Parameter(torch.zeros(1, 1 + self.pos_grid[0] * self.pos_grid[1],
                                                      embed_dim))
        self.blocks = nn.ModuleList(
            Block(embed_dim, num_heads, ffn_ratio, ffn, layerscale_init, qkv_bias, norm_eps,
                  drop_path * i / max(depth - 1, 1)) for i in range(depth))
        self.norm = nn.LayerNorm(embed_dim, eps=norm_eps)
        self._init_weights()

    def _init_weights(self) -> None:
        for p in (self.cls_token, self.storage_tokens):
            nn.init.normal_(p, std=0.02)
        if self.position == "learned":
            nn.init.trunc_normal_(self.pos_embed, std=0.02)
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.trunc_normal_(m.weight, std=0.02)
                if m.bias is not None:
                    nn.init.zeros_(m.bias)

    def learned_position(self, h: int, w: int) -> torch.Tensor:
        """(1, 1 + h*w, D): cls + the reference grid's embedding resized to (h, w)."""
        cls_pos, grid = self.pos_embed[:, :1], self.pos_embed[:, 1:]
        if (h, w) != self.pos_grid:
            grid = grid.reshape(1, *self.pos_grid, -1).permute(0, 3, 1, 2)
            grid = F.interpolate(grid.float(), size=(h, w), mode="bicubic", align_corners=False)
            grid = grid.permute(0, 2, 3, 1).flatten(1, 2).to(cls_pos.dtype)
        return torch.cat([cls_pos, grid], 1)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        b, _, height, width = images.shape
        if height % self.patch_size or width % self.patch_size:
            raise ValueError(f"image size {height}x{width} is not a multiple of the patch size "
                             f"{self.patch_size}")
        patches = self.patch_embed(images)                       # (B, D, h, w)
        h, w = patches.shape[-2:]
        x = torch.cat([self.cls_token.expand(b, -1, -1), patches.flatten(2).transpose(1, 2)], 1)
        rope = None
        if self.position == "learned":
            x = x + self.learned_position(h, w)
        else:
            rope = self.rope_embed(h, w)
        x = torch.cat([x[:, :1], self.storage_tokens.expand(b, -1, -1), x[:, 1:]], 1)
        prefix = 1 + self.n_storage_tokens
        for block in self.blocks:
            x = block(x, rope, prefix)
        return self.norm(x)[:, prefix:].reshape(b, h, w, self.embed_dim)
