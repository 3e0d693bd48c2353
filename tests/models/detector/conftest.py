"""Generated detection sets (no renderer): cabinet-like images with coloured door panels
(movable parts) and a dark bar handle on each, written through the project's COCO exporter into
`<root>/coco/<split>/`, exactly as `vitacman-build` lays them out."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vitacman.data.coco import export_coco

TINY_NET = {
    "image_size": [128, 96],
    "backbone": {"size": None, "embed_dim": 64, "depth": 2, "num_heads": 2, "patch_size": 16,
                 "n_storage_tokens": 2, "layerscale_init": 0.1, "position": "rope"},
    "head": {"d_model": 64, "nhead": 2, "enc_layers": 1, "dec_layers": 2, "ffn_dim": 128,
             "num_queries": 30},
    "postprocess": {"score_threshold": 0.3, "nms_iou": 0.7, "top_k": 20, "max_detections": 10},
}


def synthetic_view(rng: np.random.Generator, index: int, split: str, size=(128, 96)) -> dict:
    """One (H, W) view: one or two door panels on a grey cabinet, a handle bar on each."""
    width, height = size
    rgb = np.full((height, width, 3), 90, np.uint8) + rng.integers(0, 20, (1, 1, 3)).astype(
        np.uint8)
    movable = np.zeros((height, width), np.int16)
    holdable = np.zeros((height, width), np.int16)
    n_doors = 1 + index % 2
    slot = width // n_doors
    for k in range(1, n_doors + 1):
        x0 = (k - 1) * slot + int(rng.integers(3, 10))
        x1 = k * slot - int(rng.integers(3, 10))
        y0, y1 = int(rng.integers(4, 16)), height - int(rng.integers(4, 16))
        rgb[y0:y1, x0:x1] = rng.integers(140, 250, 3)
        movable[y0:y1, x0:x1] = k
        hx = x1 - 11 if k % 2 else x0 + 5
        hy = int(rng.integers(y0 + 5, y1 - 30))
        rgb[hy:hy + 24, hx:hx + 6] = 20
        holdable[hy:hy + 24, hx:hx + 6] = k
    return {"sample_id": f"synth_{index:04d}/v000", "object_id": f"synth_{index:04d}",
            "category": "storage_furniture", "split": split, "rgb": rgb,
            "movable_image": movable, "holdable_image": holdable}


def write_synthetic_coco(root: Path, n_images: int = 6, seed: int = 0,
                         splits=("train", "val", "test")) -> Path:
    """The same `n_images` generated views as every split's COCO set (an overfitting set)."""
    for split in splits:
        rng = np.random.default_rng(seed)
        export_coco((synthetic_view(rng, i, split) for i in range(n_images)), root / "coco",
                    split)
    return root
