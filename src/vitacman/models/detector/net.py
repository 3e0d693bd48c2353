"""The part detector: DINO-style ViT backbone + DETR head, built from a plain config dict.

Input: RGB images (B, 3, H, W) as floats in [0, 1], (H, W) = `image_size` reversed;
normalised inside with the ImageNet mean and std (DINO's). The ViT sees them resized to
`backbone_image_size` (multiples of the patch size; default `image_size`), the head's spatial
prior at full size: a cheap ViT on a downsampled image, fine conv features where handles are.
Output: the DETR head's per-layer logits (L, B, Q, 2) (class 0 = holdable, 1 = movable: COCO
category id - 1) and boxes (L, B, Q, 4) in normalised cxcywh, the first layer's references
(B, Q, 4) and, with the head's `query_selection`, the encoder proposals (see `detr.DETRHead`).

Config (`model.net`): `image_size` [W, H]; `backbone_image_size` [W, H] or null; `backbone`
(`size` small|base|large or explicit `embed_dim`, `depth`, `num_heads`, plus the `vit.ViT`
arguments and `pretrained`: a local DINOv2/DINOv3 checkpoint or null); `head` (`detr.DETRHead`
arguments; `prior_stride` null: half a token's stride in input pixels); `postprocess` (read by
the predictor, ignored here).
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import nn

from vitacman.models.detector.detr import DETRHead
from vitacman.models.detector.pretrained import load_pretrained_backbone
from vitacman.models.detector.vit import SIZES, ViT

NUM_CLASSES = 2
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class DetectorNet(nn.Module):
    def __init__(self, backbone: ViT, head: DETRHead, image_size: tuple[int, int],
                 backbone_image_size: tuple[int, int] | None = None):
        super().__init__()
        self.backbone, self.head = backbone, head
        self.image_size = tuple(int(s) for s in image_size)  # (W, H)
        self.backbone_image_size = tuple(int(s) for s in backbone_image_size or image_size)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1),
                             persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1),
                             persistent=False)

    def forward(self, images: torch.Tensor) -> dict[str, torch.Tensor]:
        normalised = (images - self.mean) / self.std
        small = normalised
        if self.backbone_image_size != self.image_size:
            if (images.shape[-1], images.shape[-2]) != self.image_size:
                raise ValueError(f"images are {images.shape[-1]}x{images.shape[-2]}, the "
                                 f"network takes {self.image_size[0]}x{self.image_size[1]}")
            small = nn.functional.interpolate(normalised, size=self.backbone_image_size[::-1],
                                              mode="bilinear", antialias=True,
                                              align_corners=False)
        return self.head(self.backbone(small), normalised)


def backbone_args(cfg: Mapping) -> dict:
    """ViT keyword arguments of a backbone config: a named size filled in, `pretrained` and
    `size` removed."""
    args = {k: v for k, v in cfg.items() if k not in ("size", "pretrained")}
    size = cfg.get("size")
    if size is not None:
        if size not in SIZES:
            raise ValueError(f"model.net.backbone.size {size!r}: known sizes {sorted(SIZES)}")
        for key, value in zip(("embed_dim", "depth", "num_heads"), SIZES[size], strict=True):
            args.setdefault(key, value)
    return args


def build_detector(net: Mapping) -> DetectorNet:
    """A DetectorNet from `model.net`; loads `backbone.pretrained` when it is set."""
    for key in ("image_size", "backbone", "head"):
        if key not in net:
            raise ValueError(f"model.net has no {key!r}")
    width, height = (int(s) for s in net["image_size"])
    small_w, small_h = (int(s) for s in net.get("backbone_image_size") or (width, height))
    backbone = ViT(**backbone_args(net["backbone"]))
    patch = backbone.patch_size
    if small_w % patch or small_h % patch:
        name = "backbone_image_size" if net.get("backbone_image_size") else "image_size"
        raise ValueError(f"model.net.{name} {small_w}x{small_h} is not a multiple of the "
                         f"patch size {patch}")
    scale = width // small_w                              # input pixels per backbone pixel
    if width % small_w or height % small_h or scale != height // small_h:
        raise ValueError(f"model.net.image_size {width}x{height} is not one integer multiple "
                         f"of backbone_image_size {small_w}x{small_h}")
    if net["backbone"].get("pretrained"):
        load_pretrained_backbone(backbone, net["backbone"]["pretrained"])
    head_args = dict(net["head"])
    if head_args.get("prior_stride") is None:
        head_args["prior_stride"] = patch * scale // 2
    head = DETRHead(backbone.embed_dim, NUM_CLASSES, **head_args)
    return DetectorNet(backbone, head, (width, height), (small_w, small_h))
