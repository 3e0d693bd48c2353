"""SAM2 from the released checkpoint (`sam2.1_hiera_large.pt`), run through the `transformers`
implementation of its image model, prompted with boxes.

The release is the facebookresearch/sam2 repository's `SAM2Base` state dict (under `model`):
the image encoder (a Hiera trunk and an FPN neck), the prompt encoder, the mask decoder, and the
video memory (memory attention, memory encoder, object pointers, temporal encodings), which a
single image with box prompts never uses. `released_to_hf` renames every tensor of the first
three (and `no_mem_embed`) to its `transformers` name (`Sam2Model`), stacks the four point
embeddings into one table, and sets the video memory aside by name (`VIDEO_ONLY`); any other key,
or a missing one, raises with the names.

`Sam2BoxPredictor` predicts as the repository's `SAM2ImagePredictor` with
`multimask_output=False`: the RGB image in [0, 1] resized to 1024 x 1024 (bilinear,
antialiased; aspect not kept), ImageNet normalisation, each box's corners scaled to that frame,
the low-resolution mask logits resized to the image (bilinear) and thresholded at 0. Frames:
image pixels (H, W), boxes xyxy in those pixels; masks (N, H, W) bool.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from vitacman.models.detector.official import to_network_input

RESOLUTION = 1024

# prefixes of the video memory: read from the file and set aside
VIDEO_ONLY = ("memory_attention.", "memory_encoder.", "maskmem_tpos_enc", "no_mem_pos_enc",
              "no_obj_ptr", "obj_ptr_proj.", "obj_ptr_tpos_proj.", "mask_downsample.",
              "no_obj_embed_spatial")


@dataclass(frozen=True)
class HieraLayout:
    """The Hiera trunk of a SAM2.1 size (`HieraLayout.of("large")` is the release)."""

    embed_dim: int
    heads: int
    stages: tuple[int, ...]
    global_blocks: tuple[int, ...]
    windows: tuple[int, ...]
    background: tuple[int, int] = (7, 7)  # the trunk's positional embedding grid

    @classmethod
    def of(cls, size) -> HieraLayout:
        """A released size's name (tiny | small | base_plus | large), or the fields as a
        mapping (e.g. a config's; tests)."""
        if isinstance(size, HieraLayout):
            return size
        if not isinstance(size, str):
            return cls(**{k: v if isinstance(v, str | int | float) else tuple(v)
                          for k, v in dict(size).items()})
        sizes = {"tiny": cls(96, 1, (1, 2, 7, 2), (5, 7, 9), (8, 4, 14, 7)),
                 "small": cls(96, 1, (1, 2, 11, 2), (7, 10, 13), (8, 4, 14, 7)),
                 "base_plus": cls(112, 2, (2, 3, 16, 3), (12, 16, 20), (8, 4, 14, 7), (14, 14)),
                 "large": cls(144, 2, (2, 6, 36, 4), (23, 33, 43), (8, 4, 16, 8))}
        if size not in sizes:
            raise ValueError(f"SAM2 size {size!r} is not known (expected one of {list(sizes)})")
        return sizes[size]


def hf_config(layout: HieraLayout):
    """The `transformers` Sam2Config of a SAM2.1 image model with this trunk."""
    from transformers import Sam2Config, Sam2HieraDetConfig, Sam2VisionConfig

    widths = [layout.embed_dim * 2 ** i for i in range(4)]
    backbone = Sam2HieraDetConfig(
        hidden_size=layout.embed_dim, num_attention_heads=layout.heads,
        blocks_per_stage=list(layout.stages), embed_dim_per_stage=widths,
        num_attention_heads_per_stage=[layout.heads * 2 ** i for i in range(4)],
        global_attention_blocks=list(layout.global_blocks),
        window_size_per_stage=list(layout.windows),
        window_positional_embedding_background_size=list(layout.background))
    vision = Sam2VisionConfig(backbone_config=backbone, backbone_channel_list=widths[::-1])
    return Sam2Config(vision_config=vision)


def _mlp(prefix: str, n_layers: int) -> list[tuple[str, str]]:
    """An MLP's `layers.i` -> transformers' proj_in, layers.(i - 1), proj_out (`prefix`: a
    pattern with one group, the MLP's name)."""
    names = ["proj_in", *[f"layers.{i}" for i in range(n_layers - 2)], "proj_out"]
    return [(rf"{prefix}\.layers\.{i}\.", rf"\1.{name}.") for i, name in enumerate(names)]


# (pattern, replacement) applied in order to each released name; none applies twice
RENAMES = [
    (r"^image_encoder\.trunk\.", "vision_encoder.backbone."),
    (r"^image_encoder\.neck\.convs\.(\d+)\.conv\.", r"vision_encoder.neck.convs.\1."),
    (r"\.patch_embed\.proj\.", ".patch_embed.projection."),
    (r"(backbone\.blocks\.\d+)\.norm(\d)\.", r"\1.layer_norm\2."),
    *_mlp(r"(backbone\.blocks\.\d+\.mlp)", 2),
    (r"^sam_prompt_encoder\.", "prompt_encoder."),
    (r"^prompt_encoder\.mask_downscaling\.0\.", "prompt_encoder.mask_embed.conv1."),
    (r"^prompt_encoder\.mask_downscaling\.1\.", "prompt_encoder.mask_embed.layer_norm1."),
    (r"^prompt_encoder\.mask_downscaling\.3\.", "prompt_encoder.mask_embed.conv2."),
    (r"^prompt_encoder\.mask_downscaling\.4\.", "prompt_encoder.mask_embed.layer_norm2."),
    (r"^prompt_encoder\.mask_downscaling\.6\.", "prompt_encoder.mask_embed.conv3."),
    (r"^sam_mask_decoder\.", "mask_decoder."),
    (r"\.out_proj\.", ".o_proj."),
    (r"(transformer\.layers\.\d+)\.norm(\d)\.", r"\1.layer_norm\2."),
    (r"transformer\.norm_final_attn\.", "transformer.layer_norm_final_attn."),
    *_mlp(r"(transformer\.layers\.\d+\.mlp)", 2),
    (r"mask_decoder\.output_upscaling\.0\.", "mask_decoder.upscale_conv1."),
    (r"mask_decoder\.output_upscaling\.1\.", "mask_decoder.upscale_layer_norm."),
    (r"mask_decoder\.output_upscaling\.3\.", "mask_decoder.upscale_conv2."),
    *_mlp(r"(output_hypernetworks_mlps\.\d+)", 3),
    *_mlp(r"(iou_prediction_head)", 3),
    *_mlp(r"(pred_obj_score_head)", 3),
    (r"^no_mem_embed$", "no_memory_embedding"),
]
_RENAMES = [(re.compile(p), r) for p, r in RENAMES]
POSITIONAL = "sam_prompt_encoder.pe_layer.positional_encoding_gaussian_matrix"
POINTS = re.compile(r"^sam_prompt_encoder\.point_embeddings\.(\d)\.weight$")


def hf_name(name: str) -> str:
    for pattern, replacement in _RENAMES:
        name = pattern.sub(replacement, name)
    return name


def released_to_hf(state: dict[str, torch.Tensor], expected: dict[str, torch.Size]
                   ) -> dict[str, torch.Tensor]:
    """The released state dict under `transformers` names (`expected`: the model's names and
    shapes); the video memory is set aside, anything else that does not fit raises."""
    out: dict[str, torch.Tensor] = {}
    points: dict[int, torch.Tensor] = {}
    unexpected = []
    for name, tensor in state.items():
        if name.startswith(VIDEO_ONLY):
            continue
        if name == POSITIONAL:  # the prompts' and the image's positional encodings
            out["prompt_encoder.shared_embedding.positional_embedding"] = tensor
            out["shared_image_embedding.positional_embedding"] = tensor
        elif (m := POINTS.match(name)) is not None:
            points[int(m.group(1))] = tensor
        elif (target := hf_name(name)) in expected:
            out[target] = tensor
        else:
            unexpected.append(name)
    if points:
        out["prompt_encoder.point_embed.weight"] = torch.cat([points[i] for i in sorted(points)])
    missing = [k for k in expected if k not in out]
    wrong = [f"{k} {tuple(v.shape)} (expected {tuple(expected[k])})" for k, v in out.items()
             if k in expected and tuple(v.shape) != tuple(expected[k])]
    if missing or unexpected or wrong:
        raise ValueError(f"not a SAM2 state dict of this size: {len(missing)} missing (e.g. "
                         f"{missing[:3]}), {len(unexpected)} unexpected (e.g. {unexpected[:3]}),"
                         f" {len(wrong)} of another shape (e.g. {wrong[:2]})")
    return out


def build_model(layout: HieraLayout):
    """A `transformers` Sam2Model with this trunk (random weights)."""
    from transformers import Sam2Model

    return Sam2Model(hf_config(layout))


def load_released(path: str | Path, layout: HieraLayout):
    """The released checkpoint (`{"model": state}` or the state itself) in a Sam2Model."""
    blob = torch.load(Path(path), map_location="cpu", weights_only=True)
    state = blob.get("model", blob) if isinstance(blob, dict) else blob
    model = build_model(layout)
    expected = {k: v.shape for k, v in model.state_dict().items()}
    model.load_state_dict(released_to_hf(state, expected), strict=True)
    return model.eval()


class Sam2BoxPredictor:
    """rgb (H, W, 3) uint8 and boxes (N, 4) xyxy pixels -> masks (N, H, W) bool."""

    def __init__(self, model, device: str = "cpu") -> None:
        self.model = model.to(device).eval()
        self.device = device

    def tensor(self, rgb: np.ndarray) -> torch.Tensor:
        """(1, 3, 1024, 1024) float32: the network's input of an image (the same square resize
        and normalisation as the authors' detector)."""
        return to_network_input(rgb, RESOLUTION)

    @torch.no_grad()
    def __call__(self, rgb: np.ndarray, boxes_xyxy: np.ndarray) -> np.ndarray:
        if rgb.ndim != 3 or rgb.shape[2] != 3:
            raise ValueError(f"SAM2 takes an (H, W, 3) RGB image, got {rgb.shape}")
        h, w = rgb.shape[:2]
        boxes = np.asarray(boxes_xyxy, np.float32).reshape(-1, 4)
        if not len(boxes):
            return np.zeros((0, h, w), bool)
        scale = np.float32([RESOLUTION / w, RESOLUTION / h] * 2)
        out = self.model(pixel_values=self.tensor(rgb).to(self.device),
                         input_boxes=torch.from_numpy(boxes * scale)[None].to(self.device),
                         multimask_output=False)
        logits = out.pred_masks[0, :, 0].float()  # (N, 256, 256)
        logits = F.interpolate(logits[:, None], (h, w), mode="bilinear", align_corners=False)
        return (logits[:, 0] > 0).cpu().numpy()
