"""The detection datamodule reads the COCO export: boxes match the masks, crops and flips
move boxes with the pixels; the part crops of the handle detector hold each movable part's
handle where its pixels are."""

import json

import numpy as np
import pytest
import torch
from tests.models.detector.conftest import synthetic_view, write_synthetic_coco

from vitacman.data.detection import (
    CocoDetectionDataset,
    DetectionDataModule,
    PartCropDataset,
    coco_split_dir,
)
from vitacman.perception.part_crops import crop_windows, to_crop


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


def test_more_datasets_join_the_training_images_and_leave_val_alone(tmp_path):
    """Two roots: the training set is both train splits (each image once, in order), with a
    seed of its own for each member's augmentation draws; val is the first root's."""
    write_synthetic_coco(tmp_path / "a", n_images=3)
    write_synthetic_coco(tmp_path / "b", n_images=2)
    dm = DetectionDataModule(tmp_path / "a", image_size=(128, 96), batch_size=2,
                             more_datasets=[tmp_path / "b"],
                             augment={"hflip": 0.5})
    dm.setup("fit")
    alone = CocoDetectionDataset(coco_split_dir(tmp_path / "b", "train"), (128, 96))
    assert len(dm.train_set) == 3 + 2 and len(dm.val_set) == len(
        CocoDetectionDataset(coco_split_dir(tmp_path / "a", "val"), (128, 96)))
    assert [m.seed for m in dm.train_set.datasets] == [0, 1000]
    dm.train_set.set_epoch(4)
    assert [m.epoch for m in dm.train_set.datasets] == [4, 4]
    dm.train_set.datasets[1].augment = alone.augment  # unaugmented: the same image as alone
    torch.testing.assert_close(dm.train_set[3]["image"], alone[0]["image"])
    with pytest.raises(FileNotFoundError, match="no COCO 'train' set"):
        DetectionDataModule(tmp_path / "a", image_size=(128, 96),
                            more_datasets=[tmp_path / "missing"])


def handle_of_each_door(view) -> list[tuple[np.ndarray, np.ndarray]]:
    """(door box, its handle's box), xyxy pixels, per door of a synthetic view."""
    out = []
    for k in np.unique(view["movable_image"][view["movable_image"] > 0]):
        boxes = []
        for mask in (view["movable_image"] == k, view["holdable_image"] == k):
            ys, xs = np.nonzero(mask)
            boxes.append(np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], float))
        boxes[0] = np.minimum(boxes[0], boxes[1])[:2].tolist() + np.maximum(boxes[0],
                                                                            boxes[1])[2:].tolist()
        out.append((np.array(boxes[0]), boxes[1]))
    return out


def test_part_crops_hold_each_doors_handle_on_its_pixels(tmp_path):
    write_synthetic_coco(tmp_path, n_images=4)
    ds = PartCropDataset(coco_split_dir(tmp_path, "train"), 128, {"margin": 0.1})
    rng = np.random.default_rng(0)
    expected = [pair for i in range(4) for pair in handle_of_each_door(
        synthetic_view(rng, i, "train"))]
    assert len(ds) == len(expected) == 6                   # 1 + 2 + 1 + 2 doors
    gt = ds.ground_truth()
    assert sorted(gt.getImgIds()) == list(range(1, 7))
    for k, (door, handle) in enumerate(expected):
        item = ds[k]
        assert item["image"].shape == (3, 128, 128) and item["orig_size"].tolist() == [128, 128]
        assert item["image_id"] == k + 1 and (item["labels"] == 0).all()
        window = crop_windows(door[None], 0.1)[0]
        own = to_crop(handle[None], window, 128)[0]
        xyxy = torch.cat([item["boxes"][:, :2] - item["boxes"][:, 2:] / 2,
                          item["boxes"][:, :2] + item["boxes"][:, 2:] / 2], 1).numpy() * 128
        assert np.abs(xyxy - own).max(1).min() < 1e-4         # the door's own handle is there
        image = (item["image"].permute(1, 2, 0).numpy() * 255).round()
        x0, y0, x1, y1 = np.round(own).astype(int)
        assert x1 - x0 >= 6                                     # the 6-px bar, not shrunk
        assert (image[y0 + 1:y1 - 1, x0 + 1:x1 - 1].max(-1) < 60).all()   # on its dark pixels
        beside = [image[y0 + 1:y1 - 1, x0 - 4:x0 - 1], image[y0 + 1:y1 - 1, x1 + 1:x1 + 4]]
        assert any((side.max(-1) > 100).all() for side in beside)       # the door next to it
        anns = gt.loadAnns(gt.getAnnIds(imgIds=[k + 1]))
        assert len(anns) == len(xyxy)
        got = np.array([[a["bbox"][0], a["bbox"][1], a["bbox"][0] + a["bbox"][2],
                         a["bbox"][1] + a["bbox"][3]] for a in anns])
        np.testing.assert_allclose(np.sort(got, 0), np.sort(xyxy, 0), atol=1e-3)


def test_part_crop_jitter_is_per_epoch_and_the_val_crops_are_fixed(tmp_path):
    write_synthetic_coco(tmp_path, n_images=3)
    dm = DetectionDataModule(tmp_path, image_size=(64, 64), batch_size=2,
                             crops={"margin": 0.1, "shift": 0.1, "scale": 0.2})
    dm.setup("fit")
    first = dm.train_set[0]["image"]
    assert torch.equal(first, dm.train_set[0]["image"])
    dm.train_set.set_epoch(1)
    assert not torch.equal(first, dm.train_set[0]["image"])
    # the loader's worker process sees the epoch too (a persistent one would keep epoch 0)
    dm.num_workers, dm.batch_size = 1, 1
    dm.train_set.set_epoch(0)
    loader = dm.train_dataloader()
    by_epoch = []
    for epoch in (0, 1):
        dm.train_set.set_epoch(epoch)
        by_epoch.append(sorted(b["images"].sum().item() for b in loader))
    assert by_epoch[0] != by_epoch[1]
    plain = PartCropDataset(coco_split_dir(tmp_path, "val"), 64, {"margin": 0.1})
    assert torch.equal(dm.val_set[0]["image"], plain[0]["image"])
    batch = next(iter(dm.val_dataloader()))
    assert batch["images"].shape == (1, 3, 64, 64)


def test_part_crops_refuse_bad_settings(tmp_path):
    write_synthetic_coco(tmp_path, n_images=2)
    with pytest.raises(ValueError, match="square"):
        DetectionDataModule(tmp_path, image_size=(64, 48), crops={"margin": 0.1})
    with pytest.raises(ValueError, match="margin"):
        PartCropDataset(coco_split_dir(tmp_path, "val"), 64, {"shift": 0.1})
