"""Official DINOv3 / DINOv2 state dicts (synthetic, in the official key layout) load into the
ViT, and the loaded ViT computes what a functional forward written from the raw dict computes."""

import math

import pytest
import torch
import torch.nn.functional as F

from vitacman.models.detector.pretrained import load_pretrained_backbone, map_official_state
from vitacman.models.detector.vit import ViT

D, HEADS, DEPTH, PATCH, REG = 32, 2, 2, 16, 4


def official_state(kind: str, gen: torch.Generator, grid: int = 3) -> dict:
    """Random tensors under the official names and shapes (DINOv3: storage tokens, RoPE
    periods, qkv bias mask; DINOv2: register tokens, learned pos_embed, chunked blocks)."""
    r = lambda *s: torch.randn(*s, generator=gen) * 0.2  # noqa: E731
    state = {"cls_token": r(1, 1, D), "mask_token": r(1, D),
             "patch_embed.proj.weight": r(D, 3, PATCH, PATCH), "patch_embed.proj.bias": r(D),
             "norm.weight": 1 + r(D), "norm.bias": r(D)}
    if kind == "dinov3":
        state["storage_tokens"] = r(1, REG, D)
        hd = D // HEADS
        state["rope_embed.periods"] = 100.0 ** (2 * torch.arange(hd // 4) / (hd // 2))
    else:
        state["register_tokens"] = r(1, REG, D)
        state["pos_embed"] = r(1, 1 + grid * grid, D)
    for i in range(DEPTH):
        p = f"blocks.{i}." if kind == "dinov3" else f"blocks.0.{i}."
        state.update({p + "norm1.weight": 1 + r(D), p + "norm1.bias": r(D),
                      p + "attn.qkv.weight": r(3 * D, D), p + "attn.qkv.bias": r(3 * D),
                      p + "attn.proj.weight": r(D, D), p + "attn.proj.bias": r(D),
                      p + "ls1.gamma": r(D), p + "norm2.weight": 1 + r(D), p + "norm2.bias": r(D),
                      p + "mlp.fc1.weight": r(4 * D, D), p + "mlp.fc1.bias": r(4 * D),
                      p + "mlp.fc2.weight": r(D, 4 * D), p + "mlp.fc2.bias": r(D),
                      p + "ls2.gamma": r(D)})
        if kind == "dinov3":
            state[p + "attn.qkv.bias_mask"] = torch.cat([torch.ones(D), torch.zeros(D),
                                                         torch.ones(D)])
    return state


def reference_forward(state: dict, kind: str, image: torch.Tensor, eps: float) -> torch.Tensor:
    """The official computation written out from the raw tensors: (B, h*w, D) patch tokens."""
    b = image.shape[0]
    x = F.conv2d(image, state["patch_embed.proj.weight"], state["patch_embed.proj.bias"],
                 stride=PATCH)
    h, w = x.shape[-2:]
    x = x.flatten(2).transpose(1, 2)
    cls = state["cls_token"].expand(b, -1, -1)
    if kind == "dinov2":
        pos = state["pos_embed"]
        g = int(math.isqrt(pos.shape[1] - 1))
        grid = F.interpolate(pos[:, 1:].reshape(1, g, g, D).permute(0, 3, 1, 2), size=(h, w),
                             mode="bicubic", align_corners=False).permute(0, 2, 3, 1)
        x, cls = x + grid.reshape(1, h * w, D), cls + pos[:, :1]
        reg = state["register_tokens"]
    else:
        reg = state["storage_tokens"]
    x = torch.cat([cls, reg.expand(b, -1, -1), x], 1)
    hd = D // HEADS
    if kind == "dinov3":  # axial RoPE, coordinates in [-1, 1], angles 2 pi c / period
        ys, xs = (torch.arange(h) + 0.5) / h * 2 - 1, (torch.arange(w) + 0.5) / w * 2 - 1
        cy, cx = torch.meshgrid(ys, xs, indexing="ij")
        periods = state["rope_embed.periods"]
        ang = torch.cat([2 * math.pi * cy.reshape(-1, 1) / periods,
                         2 * math.pi * cx.reshape(-1, 1) / periods], 1)
        ang = torch.cat([ang, ang], 1)
    for i in range(DEPTH):
        p = f"blocks.{i}." if kind == "dinov3" else f"blocks.0.{i}."
        y = F.layer_norm(x, (D,), state[p + "norm1.weight"], state[p + "norm1.bias"], eps)
        bias = state[p + "attn.qkv.bias"] * state.get(p + "attn.qkv.bias_mask", 1.0)
        q, k, v = F.linear(y, state[p + "attn.qkv.weight"], bias).reshape(
            b, -1, 3, HEADS, hd).permute(2, 0, 3, 1, 4)
        if kind == "dinov3":
            n0 = 1 + REG
            rot = lambda t: torch.cat([-t[..., hd // 2:], t[..., :hd // 2]], -1)  # noqa: E731
            q = torch.cat([q[..., :n0, :], q[..., n0:, :] * ang.cos() + rot(q[..., n0:, :])
                           * ang.sin()], -2)
            k = torch.cat([k[..., :n0, :], k[..., n0:, :] * ang.cos() + rot(k[..., n0:, :])
                           * ang.sin()], -2)
        att = torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(hd), -1) @ v
        att = F.linear(att.transpose(1, 2).reshape(b, -1, D), state[p + "attn.proj.weight"],
                       state[p + "attn.proj.bias"])
        x = x + state[p + "ls1.gamma"] * att
        y = F.layer_norm(x, (D,), state[p + "norm2.weight"], state[p + "norm2.bias"], eps)
        y = F.linear(F.gelu(F.linear(y, state[p + "mlp.fc1.weight"], state[p + "mlp.fc1.bias"])),
                     state[p + "mlp.fc2.weight"], state[p + "mlp.fc2.bias"])
        x = x + state[p + "ls2.gamma"] * y
    x = F.layer_norm(x, (D,), state["norm.weight"], state["norm.bias"], eps)
    return x[:, 1 + REG:]


@pytest.mark.parametrize("kind", ["dinov3", "dinov2"])
def test_official_checkpoint_loads_and_computes_the_reference(kind, tmp_path):
    gen = torch.Generator().manual_seed(0)
    state = official_state(kind, gen)
    eps = 1e-5 if kind == "dinov3" else 1e-6
    vit = ViT(embed_dim=D, depth=DEPTH, num_heads=HEADS, patch_size=PATCH, n_storage_tokens=REG,
              position="rope" if kind == "dinov3" else "learned", pos_grid=(3, 3), norm_eps=eps)
    path = tmp_path / "ckpt.pth"
    torch.save({"teacher": {f"backbone.{k}": v for k, v in state.items()}}, path)
    assert load_pretrained_backbone(vit, path) == kind
    image = torch.randn(2, 3, 4 * PATCH, 5 * PATCH, generator=gen)
    with torch.no_grad():
        got = vit.eval()(image)
    assert got.shape == (2, 4, 5, D)
    expected = reference_forward(state, kind, image, eps)
    torch.testing.assert_close(got.reshape(2, 20, D), expected, rtol=1e-4, atol=1e-4)


def test_k_bias_is_masked_and_a_mismatch_is_refused(tmp_path):
    state = official_state("dinov3", torch.Generator().manual_seed(1))
    vit = ViT(embed_dim=D, depth=DEPTH, num_heads=HEADS, n_storage_tokens=REG)
    mapped = map_official_state(state, vit)
    assert torch.all(mapped["blocks.0.attn.qkv.bias"][D:2 * D] == 0)
    assert "mask_token" not in mapped and not any(k.endswith("bias_mask") for k in mapped)
    path = tmp_path / "ckpt.pth"
    torch.save(state, path)
    wrong = ViT(embed_dim=D, depth=DEPTH + 1, num_heads=HEADS, n_storage_tokens=REG)
    with pytest.raises(ValueError, match="missing.*blocks.2"):
        load_pretrained_backbone(wrong, path)
