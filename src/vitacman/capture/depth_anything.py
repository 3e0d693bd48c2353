"""Depth Anything V2 (relative disparity) from the authors' released file, run through the
`transformers` implementation of its architecture.

The release (`depth_anything_v2_vitl.pth`, a plain state dict; the Vi-TacMan README: encoder
vitl, features 256, out_channels [256, 512, 1024, 1024]) is laid out as the Depth-Anything-V2
repository's `DepthAnythingV2`: a DINOv2 ViT/14 (`pretrained.*`, one fused qkv a block) and a
DPT head (`depth_head.*`). `key_pairs` names every tensor of that layout beside its
`transformers` name (`DepthAnythingForDepthEstimation`, the qkv split in three), so the file
loads by name with no missing or unexpected key, and a state dict of the other layout maps
back the same way.

`DepthAnythingV2` predicts as the authors' depth predictor does: the RGB image in [0, 1] resized
(bicubic) so that its shorter side is at least `input_size`, both sides multiples of 14, the
aspect kept; ImageNet normalisation; the ViT's positional embeddings resampled by the DINOv2
rule (scale (n + 0.1) / sqrt(N), bicubic); the disparity resized back to the image (bilinear,
corners aligned). Frames: image pixels (H, W) in, disparity (H, W) out, up to scale and shift.
"""

from __future__ import annotations

import math
import types
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
PATCH = 14
POS_OFFSET = 0.1  # DINOv2's interpolation offset (its `interpolate_offset`)

# encoder -> (width, blocks, heads, the blocks whose outputs feed the head); vitg (SwiGLU) is
# not supported
ENCODERS = {"vits": (384, 12, 6, (2, 5, 8, 11)), "vitb": (768, 12, 12, (2, 5, 8, 11)),
            "vitl": (1024, 24, 16, (4, 11, 17, 23))}


@dataclass(frozen=True)
class Layout:
    """Sizes of a Depth Anything V2 model (`Layout.of("vitl", 256, [256, 512, 1024, 1024])`
    is the release); tests shrink the ViT."""

    embed_dim: int
    depth: int
    heads: int
    taps: tuple[int, ...]            # 0-based blocks read by the head
    features: int = 256
    out_channels: tuple[int, ...] = (256, 512, 1024, 1024)
    image_size: int = 518            # the positional embeddings' grid: image_size / 14 a side
    head_features: int = 32
    mlp_ratio: int = 4

    @classmethod
    def of(cls, encoder: str | None = None, features: int = 256,
           out_channels=(256, 512, 1024, 1024), **sizes) -> Layout:
        """A released encoder's name (vits | vitb | vitl) with the head's sizes; without one,
        every field given (e.g. a config's; tests)."""
        if encoder is None:
            return cls(features=int(features), out_channels=tuple(out_channels),
                       **{k: v if isinstance(v, str | int | float) else tuple(v)
                          for k, v in sizes.items()})
        if sizes:
            raise ValueError(f"Depth Anything V2: give the encoder {encoder!r} or its sizes, "
                             f"not both ({sorted(sizes)})")
        if encoder not in ENCODERS:
            raise ValueError(f"Depth Anything V2 encoder {encoder!r} is not supported "
                             f"(expected one of {sorted(ENCODERS)})")
        dim, depth, heads, taps = ENCODERS[encoder]
        return cls(dim, depth, heads, taps, int(features), tuple(int(c) for c in out_channels))


def hf_config(layout: Layout):
    """The `transformers` DepthAnythingConfig of `layout` (relative depth)."""
    from transformers import DepthAnythingConfig, Dinov2Config

    backbone = Dinov2Config(
        hidden_size=layout.embed_dim, num_hidden_layers=layout.depth,
        num_attention_heads=layout.heads, intermediate_size=layout.embed_dim * layout.mlp_ratio,
        mlp_ratio=layout.mlp_ratio, image_size=layout.image_size, patch_size=PATCH,
        layerscale_value=1.0, layer_norm_eps=1e-6, qkv_bias=True,
        out_indices=[t + 1 for t in layout.taps], apply_layernorm=True,
        reshape_hidden_states=False)
    return DepthAnythingConfig(
        backbone_config=backbone, reassemble_hidden_size=layout.embed_dim, patch_size=PATCH,
        reassemble_factors=[4, 2, 1, 0.5], neck_hidden_sizes=list(layout.out_channels),
        fusion_hidden_size=layout.features, head_hidden_size=layout.head_features,
        head_in_index=-1, depth_estimation_type="relative")


def key_pairs(layout: Layout) -> Iterator[tuple[str, str | tuple[str, str, str]]]:
    """(released name, transformers name) for every tensor; a fused qkv pairs with its three
    (q, k, v) names."""
    wb = ("weight", "bias")
    vit, bb = "pretrained.", "backbone."
    yield vit + "cls_token", bb + "embeddings.cls_token"
    yield vit + "pos_embed", bb + "embeddings.position_embeddings"
    yield vit + "mask_token", bb + "embeddings.mask_token"
    for p in wb:
        yield f"{vit}patch_embed.proj.{p}", f"{bb}embeddings.patch_embeddings.projection.{p}"
    for i in range(layout.depth):
        src, dst = f"{vit}blocks.{i}.", f"{bb}encoder.layer.{i}."
        for p in wb:
            yield f"{src}norm1.{p}", f"{dst}norm1.{p}"
            yield f"{src}attn.qkv.{p}", tuple(f"{dst}attention.{q}_proj.{p}" for q in "qkv")
            yield f"{src}attn.proj.{p}", f"{dst}attention.o_proj.{p}"
        yield f"{src}ls1.gamma", f"{dst}layer_scale1.lambda1"
        for p in wb:
            yield f"{src}norm2.{p}", f"{dst}norm2.{p}"
            yield f"{src}mlp.fc1.{p}", f"{dst}mlp.fc1.{p}"
            yield f"{src}mlp.fc2.{p}", f"{dst}mlp.fc2.{p}"
        yield f"{src}ls2.gamma", f"{dst}layer_scale2.lambda1"
    for p in wb:
        yield f"{vit}norm.{p}", f"{bb}layernorm.{p}"
    head, neck = "depth_head.", "neck."
    for i in range(4):
        for p in wb:
            yield f"{head}projects.{i}.{p}", f"{neck}reassemble_stage.layers.{i}.projection.{p}"
            if i != 2:  # the third level keeps its size (an identity)
                yield (f"{head}resize_layers.{i}.{p}",
                       f"{neck}reassemble_stage.layers.{i}.resize.{p}")
    for i in range(4):
        yield f"{head}scratch.layer{i + 1}_rn.weight", f"{neck}convs.{i}.weight"
    for i in range(4):  # refinenet4 (the coarsest) is the first fusion layer
        src, dst = f"{head}scratch.refinenet{4 - i}.", f"{neck}fusion_stage.layers.{i}."
        for p in wb:
            yield f"{src}out_conv.{p}", f"{dst}projection.{p}"
        for unit in (1, 2):
            for conv in (1, 2):
                for p in wb:
                    yield (f"{src}resConfUnit{unit}.conv{conv}.{p}",
                           f"{dst}residual_layer{unit}.convolution{conv}.{p}")
    for src, dst in (("output_conv1", "conv1"), ("output_conv2.0", "conv2"),
                     ("output_conv2.2", "conv3")):
        for p in wb:
            yield f"{head}scratch.{src}.{p}", f"head.{dst}.{p}"


def released_to_hf(state: dict[str, torch.Tensor], layout: Layout) -> dict[str, torch.Tensor]:
    """The released state dict under `transformers` names; a missing or unexpected key raises
    with the names."""
    pairs = dict(key_pairs(layout))
    missing = [k for k in pairs if k not in state]
    unexpected = [k for k in state if k not in pairs]
    if missing or unexpected:
        raise ValueError(f"not a Depth Anything V2 state dict of this layout ({layout}): "
                         f"{len(missing)} missing (e.g. {missing[:3]}), {len(unexpected)} "
                         f"unexpected (e.g. {unexpected[:3]})")
    out = {}
    for src, dst in pairs.items():
        if isinstance(dst, tuple):
            for name, part in zip(dst, state[src].chunk(3, dim=0), strict=True):
                out[name] = part
        else:
            out[dst] = state[src]
    return out


def _dinov2_pos_encoding(self, embeddings: torch.Tensor, height: int, width: int):
    """DINOv2's rule (its vision_transformer): the patch grid's embeddings resampled bicubic by
    the scale factor (n + 0.1) / sqrt(N), no antialiasing."""
    n = embeddings.shape[1] - 1
    pos = self.position_embeddings.float()
    num = pos.shape[1] - 1
    if n == num and height == width:
        return self.position_embeddings
    side = int(math.sqrt(num))
    h0, w0 = height // PATCH, width // PATCH
    grid = pos[:, 1:].reshape(1, side, side, -1).permute(0, 3, 1, 2)
    grid = F.interpolate(grid, scale_factor=((h0 + POS_OFFSET) / side, (w0 + POS_OFFSET) / side),
                         mode="bicubic", antialias=False)
    if grid.shape[-2:] != (h0, w0):
        raise RuntimeError(f"positional embeddings resampled to {tuple(grid.shape[-2:])}, "
                           f"expected {(h0, w0)}")
    grid = grid.permute(0, 2, 3, 1).reshape(1, h0 * w0, -1)
    return torch.cat((pos[:, :1], grid), dim=1).to(embeddings.dtype)


def build_model(layout: Layout):
    """A `transformers` DepthAnythingForDepthEstimation of `layout` (random weights) whose
    positional embeddings follow DINOv2's resampling rule."""
    from transformers import DepthAnythingForDepthEstimation

    model = DepthAnythingForDepthEstimation(hf_config(layout))
    emb = model.backbone.embeddings
    emb.interpolate_pos_encoding = types.MethodType(_dinov2_pos_encoding, emb)
    return model


def input_size_of(height: int, width: int, input_size: int = 518) -> tuple[int, int]:
    """The network's (h, w) for an image: the shorter side scaled to at least `input_size`, the
    aspect kept, each side the nearest multiple of 14 (rounded up where that falls short)."""
    scale = max(input_size / height, input_size / width)

    def multiple(x: float) -> int:
        y = int(round(x / PATCH) * PATCH)
        return y if y >= input_size else int(math.ceil(x / PATCH) * PATCH)

    return multiple(height * scale), multiple(width * scale)


class DepthAnythingV2:
    """rgb (H, W, 3) uint8 -> relative disparity (H, W) float64 (the model's, >= 0)."""

    def __init__(self, model, input_size: int = 518, device: str = "cpu") -> None:
        self.model = model.to(device).eval()
        self.input_size, self.device = int(input_size), device

    @classmethod
    def from_file(cls, path: str | Path, layout: Layout, input_size: int = 518,
                  device: str = "cpu") -> DepthAnythingV2:
        """The released .pth (a state dict of `layout`, loaded by name)."""
        state = torch.load(Path(path), map_location="cpu", weights_only=True)
        model = build_model(layout)
        model.load_state_dict(released_to_hf(state, layout), strict=True)
        return cls(model, input_size, device)

    def tensor(self, rgb: np.ndarray) -> torch.Tensor:
        """(1, 3, h, w) float32: the network's input of an image."""
        h, w = input_size_of(*rgb.shape[:2], self.input_size)
        image = cv2.resize(rgb.astype(np.float32) / 255.0, (w, h), interpolation=cv2.INTER_CUBIC)
        image = (image - np.float32(IMAGENET_MEAN)) / np.float32(IMAGENET_STD)
        return torch.from_numpy(np.ascontiguousarray(image.transpose(2, 0, 1)))[None]

    @torch.no_grad()
    def __call__(self, rgb: np.ndarray) -> np.ndarray:
        if rgb.ndim != 3 or rgb.shape[2] != 3:
            raise ValueError(f"Depth Anything V2 takes an (H, W, 3) RGB image, got {rgb.shape}")
        out = self.model(pixel_values=self.tensor(rgb).to(self.device)).predicted_depth
        out = F.interpolate(out[:, None].float(), size=rgb.shape[:2], mode="bilinear",
                            align_corners=True)
        return out[0, 0].cpu().numpy().astype(np.float64)
