"""Official DINOv3 / DINOv2 backbone checkpoints -> `vit.ViT` state dicts (local files only).

DINOv3 (facebookresearch/dinov3 ViT layout): `cls_token`, `storage_tokens` (registers),
`mask_token`, `patch_embed.proj.*`, `rope_embed.periods`, `blocks.<i>.{norm1, attn.qkv,
attn.qkv.bias_mask, attn.proj, ls1.gamma, norm2, mlp.fc1/fc2 or mlp.w1/w2/w3, ls2.gamma}`,
`norm.*`. The qkv bias's `bias_mask` (1 on q and v, 0 on k) is folded into the bias.
DINOv2: `register_tokens` instead of `storage_tokens`, a learned `pos_embed` (1, 1 + g*g, D)
instead of RoPE, blocks optionally chunked as `blocks.<chunk>.<i>`. Both drop `mask_token`
(masked-image training only). Wrappers {"model" | "teacher" | "state_dict": ...} and the
prefixes `module.` / `backbone.` are unwrapped.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path

import torch
import torch.nn.functional as F

from vitacman.models.detector.vit import ViT

PREFIXES = ("module.", "backbone.")
DROPPED = ("mask_token", "local_cls_norm.weight", "local_cls_norm.bias")


def unwrap(checkpoint: Mapping) -> dict[str, torch.Tensor]:
    """The tensor dict inside a checkpoint, wrapper keys and module prefixes removed."""
    for key in ("teacher", "model", "state_dict"):
        if key in checkpoint and isinstance(checkpoint[key], Mapping):
            checkpoint = checkpoint[key]
    state = {}
    for name, tensor in checkpoint.items():
        for prefix in PREFIXES:
            if name.startswith(prefix):
                name = name[len(prefix):]
        state[name] = tensor
    return state


def layout(state: Mapping) -> str:
    """'dinov3' (RoPE + storage tokens) or 'dinov2' (learned pos_embed)."""
    if "rope_embed.periods" in state or "storage_tokens" in state:
        return "dinov3"
    if "pos_embed" in state:
        return "dinov2"
    raise ValueError("not a DINOv2/DINOv3 ViT state dict: neither 'rope_embed.periods', "
                     "'storage_tokens' nor 'pos_embed' is in it")


def map_official_state(state: Mapping, vit: ViT) -> dict[str, torch.Tensor]:
    """The official state dict renamed (and reshaped where needed) into `vit`'s names."""
    state = unwrap(state)
    kind = layout(state)
    out = {}
    for name, tensor in state.items():
        if name in DROPPED or name.endswith("attn.qkv.bias_mask"):
            continue
        name = re.sub(r"^blocks\.\d+\.(\d+)\.", r"blocks.\1.", name)  # DINOv2 block chunks
        if name == "register_tokens":
            name = "storage_tokens"
        out[name] = tensor
    for name, mask in state.items():
        if name.endswith("attn.qkv.bias_mask"):
            bias = name[: -len("_mask")]
            if not torch.isfinite(mask).all():
                raise ValueError(f"{name} holds non-finite values (an uninitialised buffer)")
            out[bias] = out[bias] * mask.to(out[bias].dtype)
    if "storage_tokens" not in out and vit.n_storage_tokens == 0:
        out["storage_tokens"] = vit.storage_tokens.detach().clone()
    if kind == "dinov2" and vit.position == "learned":
        out["pos_embed"] = _resize_pos_embed(out["pos_embed"], vit.pos_grid)
    return out


def _resize_pos_embed(pos: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
    n = pos.shape[1] - 1
    side = int(round(n ** 0.5))
    if side * side != n:
        raise ValueError(f"pos_embed has {n} patch positions: not a square grid")
    if (side, side) == tuple(grid):
        return pos
    patch = pos[:, 1:].reshape(1, side, side, -1).permute(0, 3, 1, 2).float()
    patch = F.interpolate(patch, size=tuple(grid), mode="bicubic", align_corners=False)
    return torch.cat([pos[:, :1], patch.permute(0, 2, 3, 1).flatten(1, 2).to(pos.dtype)], 1)


def load_pretrained_backbone(vit: ViT, path: str | Path) -> str:
    """Load an official checkpoint file into `vit` (strict: every tensor of both must match);
    returns the layout found. FileNotFoundError / ValueError with the offending keys."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"backbone checkpoint {path} does not exist")
    state = torch.load(path, map_location="cpu", weights_only=True)
    kind = layout(unwrap(state))
    mapped = map_official_state(state, vit)
    own = vit.state_dict()
    missing = sorted(set(own) - set(mapped))
    unexpected = sorted(set(mapped) - set(own))
    wrong = sorted(k for k in set(own) & set(mapped) if own[k].shape != mapped[k].shape)
    if missing or unexpected or wrong:
        raise ValueError(
            f"{path} ({kind}) does not fit this backbone: missing {missing[:6]}, unexpected "
            f"{unexpected[:6]}, shape mismatch {[(k, tuple(mapped[k].shape)) for k in wrong[:6]]}"
            " (set model.net.backbone sizes, patch_size, position, ffn to the checkpoint's)")
    vit.load_state_dict(mapped, strict=True)
    return kind
