"""The detection datamodule reads the COCO export: boxes match the masks, crops and flips
move boxes with the pixels."""

import json

import numpy as np
import pytest
import torch
from tests.models.detector.conftest import synthetic_view, write_synthetic_coco

from vitacman.data.detection import CocoDetectionDataset, DetectionDataModule, coco_split_dir


def mask_boxes(view):
    """cxcywh boxes normalised, from the label images: (category id, box) per instance."""
    h, w = view["movable_image"].shape
    out = []
    for k in np.unique(view["movable_image"][view["movable_image"] > 0]):
        for category, mask in ((2, (view["movable_image"] == k) | (view["holdable_image"] == k)),
                               (1, view["holdable_image"] == k)):
            ys, xs = np.nonzero(mask)
            x0, x1, y0, y1 = xs.min(), xs.max() + 1, ys.min(), ys.max() + 1
            out.append((category, [(x0 + x1) / 2 / w, (y0 + y1) / 2 / h, (x1 - x0) / w,
                                   (y1 - y0) / h]))
    return sorted(out)


def test_samples_carry_the_mask_boxes(tmp_path):
    write_synthetic_coco(tmp_path, n_images=3)
    ds = CocoDetectionDataset(coco_split_dir(tmp_path, "train"), (128, 96))
    rng = np.random.default_rng(0)
    for i in range(3):
        view = synthetic_view(rng, i, "train")
        item = ds[i]
        assert item["image"].shape == (3, 96, 128) and item["image"].max() <= 1.0
        got = sorted((int(c) + 1, b.tolist()) for c, b in zip(item["labels"], item["boxes"],
                                                                strict=True))
        expected = mask_boxes(view)
        assert [c for c, _ in got] == [c for c, _ in expected]
        np.testing.assert_allclose([b for _, b in got], [b for _, b in expected], atol=1e-6)
        torch.testing.assert_close(item["image"], torch.from_numpy(view["rgb"]).permute(2, 0, 1)
                                   .float() / 255)


def test_flip_and_crop_move_boxes_with_the_pixels(tmp_path):
    write_synthetic_coco(tmp_path, n_images=4)
    plain = CocoDetectionDataset(coco_split_dir(tmp_path, "train"), (128, 96))
    aug = CocoDetectionDataset(coco_split_dir(tmp_path, "train"), (128, 96),
                               {"hflip": 1.0, "crop_scale": [0.75, 0.75]}, seed=3)
    for i in range(4):
        image = (aug[i]["image"].permute(1, 2, 0).numpy() * 255).round()
        # handles are the only near-black pixels: their box in the augmented image
        dark = (image.max(-1) < 40)
        for label, box in zip(aug[i]["labels"], aug[i]["boxes"], strict=True):
            if int(label) != 0:
                continue
            cx, cy, w, h = (box * torch.tensor([128, 96, 128, 96])).tolist()
            x0, x1 = int(np.floor(cx - w / 2 + 0.5)), int(np.ceil(cx + w / 2 - 0.5))
            y0, y1 = int(np.floor(cy - h / 2 + 0.5)), int(np.ceil(cy + h / 2 - 0.5))
            inside = dark[max(y0, 0):y1, max(x0, 0):x1]
            assert inside.mean() > 0.5  # the box lies on the (resampled) handle pixels
        assert len(aug[i]["labels"]) <= len(plain[i]["labels"])


def test_datamodule_batches_and_reports_a_missing_split(tmp_path):
    write_synthetic_coco(tmp_path, n_images=5)
    dm = DetectionDataModule(tmp_path, image_size=(128, 96), batch_size=2)
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    assert batch["images"].shape == (2, 3, 96, 128) and len(batch["targets"]) == 2
    assert batch["orig_sizes"].tolist() == [[96, 128], [96, 128]]
    ann = json.loads((tmp_path / "coco" / "train" / "annotations.json").read_text())
    assert set(batch["image_ids"].tolist()) <= {im["id"] for im in ann["images"]}
    write_synthetic_coco(tmp_path / "train_only", n_images=2, splits=("train",))
    with pytest.raises(FileNotFoundError, match="no COCO 'val' set"):
        DetectionDataModule(tmp_path / "train_only", image_size=(128, 96))
