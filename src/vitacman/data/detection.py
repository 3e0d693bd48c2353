"""Detection training data: the COCO export of `vitacman-build` as (image, boxes) samples.

Reads `<dataset root>/coco/<split>/annotations.json` and its `images/`. A sample:

    image (3, H, W) float32 in [0, 1], RGB, resized to `image_size` (W, H)
    labels (T,) int64: COCO category id - 1 (0 = holdable, 1 = movable)
    boxes (T, 4) float32: normalised cxcywh (x right, y down, in [0, 1])
    image_id int (the COCO id), orig_size (H0, W0) int64

Training augmentations (`augment`), drawn from `numpy.random.default_rng([seed, index,
epoch])`: a random crop keeping a fraction in `crop_scale` of each side (boxes clipped, those
left under `min_box_px` pixels wide or high dropped), a horizontal flip with probability
`hflip`, and brightness / contrast jitter (factors in 1 +- `brightness` / `contrast`).

`PartCropDataset` gives the handle detector's samples instead: a square crop around each
movable part (`vitacman.perception.part_crops`) with the handles inside it.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import cv2
import lightning.pytorch as pl
import numpy as np
import torch
from pycocotools.coco import COCO
from torch.utils.data import ConcatDataset, DataLoader, Dataset

from vitacman.perception.detections import HOLDABLE, MOVABLE
from vitacman.perception.part_crops import crop_image, crop_windows, to_crop

# the augmentation seed of the i-th training set of DetectionDataModule: seed + this * i
MEMBER_SEED_STEP = 1000
DEFAULT_AUGMENT = {"crop_scale": [1.0, 1.0], "hflip": 0.0, "brightness": 0.0, "contrast": 0.0,
                   "min_box_px": 1.0}


def coco_split_dir(dataset: str | os.PathLike, split: str) -> Path:
    """`<root>/coco/<split>` of a dataset root (or of its manifest.json), checked to exist."""
    root = Path(dataset)
    if root.suffix == ".json":
        root = root.parent
    folder = root / "coco" / split
    if not (folder / "annotations.json").is_file():
        raise FileNotFoundError(f"no COCO {split!r} set at {folder / 'annotations.json'} "
                                "(build the dataset with vitacman-build)")
    return folder


def read_rgb(path: Path) -> np.ndarray:
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise FileNotFoundError(f"cannot read image {path}")
    return bgr[..., ::-1]


def augment_sample(rgb: np.ndarray, boxes: np.ndarray, labels: np.ndarray, aug: Mapping,
                   rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The training augmentations of `aug` (see the module docstring) on an image (H, W, 3)
    uint8, its boxes (T, 4) xyxy pixels and labels (T,)."""
    h0, w0 = rgb.shape[:2]
    lo, hi = aug["crop_scale"]
    if hi < 1.0 or lo < 1.0:
        s = rng.uniform(lo, hi)
        cw, ch = max(1, round(w0 * s)), max(1, round(h0 * s))
        x0, y0 = rng.integers(0, w0 - cw + 1), rng.integers(0, h0 - ch + 1)
        rgb = rgb[y0:y0 + ch, x0:x0 + cw]
        boxes = boxes - np.array([x0, y0, x0, y0], np.float32)
        boxes = np.clip(boxes, 0, np.array([cw, ch, cw, ch], np.float32))
        size = boxes[:, 2:] - boxes[:, :2]
        keep = (size >= aug["min_box_px"]).all(1)
        boxes, labels = boxes[keep], labels[keep]
    if rng.random() < aug["hflip"]:
        w = rgb.shape[1]
        rgb = rgb[:, ::-1]
        boxes = np.stack([w - boxes[:, 2], boxes[:, 1], w - boxes[:, 0], boxes[:, 3]], 1)
    if aug["brightness"] or aug["contrast"]:
        b = 1 + rng.uniform(-1, 1) * aug["brightness"]
        c = 1 + rng.uniform(-1, 1) * aug["contrast"]
        f = rgb.astype(np.float32)
        f = (f - f.mean()) * c + f.mean() * b
        rgb = np.clip(f, 0, 255).astype(np.uint8)
    return rgb, boxes, labels


class CocoDetectionDataset(Dataset):
    def __init__(self, split_dir: str | os.PathLike, image_size: tuple[int, int],
                 augment: Mapping | None = None, seed: int = 0):
        self.split_dir = Path(split_dir)
        self.annotation_file = self.split_dir / "annotations.json"
        with open(self.annotation_file, encoding="utf-8") as f:
            coco = json.load(f)
        self.images = coco["images"]
        per_image: dict[int, list] = {im["id"]: [] for im in self.images}
        for ann in coco["annotations"]:
            if not ann.get("iscrowd", 0):
                per_image[ann["image_id"]].append(ann)
        self.annotations = [per_image[im["id"]] for im in self.images]
        self.image_size = tuple(int(s) for s in image_size)
        self.augment = {**DEFAULT_AUGMENT, **(augment or {})}
        self.seed, self.epoch = int(seed), 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.images)

    def boxes(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Boxes (T, 4) xyxy pixels and labels (T,) COCO category ids of image i."""
        anns = self.annotations[i]
        xywh = np.array([a["bbox"] for a in anns], np.float32).reshape(-1, 4)
        boxes = np.concatenate([xywh[:, :2], xywh[:, :2] + xywh[:, 2:]], 1)
        return boxes, np.array([a["category_id"] for a in anns], np.int64)

    def raw(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Image (H0, W0, 3) uint8, boxes (T, 4) xyxy pixels, labels (T,) COCO category ids."""
        rgb = read_rgb(self.split_dir / "images" / self.images[i]["file_name"])
        return rgb, *self.boxes(i)

    def ground_truth(self) -> COCO:
        """The split's annotations as a pycocotools COCO (what val/mAP is scored against)."""
        with contextlib.redirect_stdout(io.StringIO()):
            return COCO(str(self.annotation_file))

    def _sample(self, rgb, boxes, labels, index: int, image_id: int, orig) -> dict:
        """The training sample of an image and its boxes (xyxy pixels): augmented, resized."""
        if any(v != DEFAULT_AUGMENT[k] for k, v in self.augment.items()):
            rng = np.random.default_rng([self.seed, index, self.epoch])
            rgb, boxes, labels = augment_sample(rgb, boxes, labels, self.augment, rng)
        h, w = rgb.shape[:2]
        width, height = self.image_size
        image = cv2.resize(np.ascontiguousarray(rgb), (width, height),
                           interpolation=cv2.INTER_AREA)
        norm = boxes / np.array([w, h, w, h], np.float32)
        cxcywh = np.concatenate([(norm[:, :2] + norm[:, 2:]) / 2, norm[:, 2:] - norm[:, :2]], 1)
        return {"image": torch.from_numpy(image).permute(2, 0, 1).float() / 255.0,
                "labels": torch.from_numpy(labels - 1),
                "boxes": torch.from_numpy(cxcywh.astype(np.float32)),
                "image_id": int(image_id),
                "orig_size": torch.tensor(orig, dtype=torch.int64)}

    def __getitem__(self, i: int) -> dict:
        rgb, boxes, labels = self.raw(i)
        return self._sample(rgb, boxes, labels, i, self.images[i]["id"], rgb.shape[:2])


class PartCropDataset(CocoDetectionDataset):
    """The handle detector's samples: one square crop (`vitacman.perception.part_crops`) per
    movable part of a COCO split, `crop_size` pixels a side, with the holdable boxes that keep
    at least `min_visible` of their area inside (clipped to it; label 0). `crops`: `margin`
    (of the window around the part), and for training `shift` / `scale`, the window jitter
    drawn per epoch. Crop k has image id k + 1 in `ground_truth()`, its boxes in crop pixels.
    `augment` as for whole images, without `crop_scale` (the window is the crop)."""

    def __init__(self, split_dir: str | os.PathLike, crop_size: int, crops: Mapping,
                 augment: Mapping | None = None, seed: int = 0):
        augment = {**(augment or {}), "crop_scale": [1.0, 1.0]}
        super().__init__(split_dir, (crop_size, crop_size), augment, seed)
        self.crop_size = int(crop_size)
        self.crops = {"shift": 0.0, "scale": 0.0, "min_visible": 0.5, **crops}
        if "margin" not in self.crops:
            raise ValueError("part crops need a `margin` (fraction of the part's longer side)")
        self.items = [(i, j) for i, anns in enumerate(self.annotations)
                      for j, a in enumerate(anns) if a["category_id"] == MOVABLE]

    def __len__(self) -> int:
        return len(self.items)

    def _window(self, k: int) -> np.ndarray:
        i, j = self.items[k]
        c = self.crops
        jitter = c["shift"] or c["scale"]
        rng = np.random.default_rng([self.seed, k, self.epoch, 1]) if jitter else None
        return crop_windows(self.boxes(i)[0][j:j + 1], c["margin"], c["shift"], c["scale"],
                            rng)[0]

    def _handles(self, k: int, window: np.ndarray) -> np.ndarray:
        """(T, 4) holdable boxes of crop k in its pixels, clipped, enough of each inside."""
        boxes, labels = self.boxes(self.items[k][0])
        boxes = to_crop(boxes[labels == HOLDABLE], window, self.crop_size)
        area = np.prod(boxes[:, 2:] - boxes[:, :2], 1)
        clipped = np.clip(boxes, 0, self.crop_size)
        inside = np.prod(np.clip(clipped[:, 2:] - clipped[:, :2], 0, None), 1)
        keep = inside >= self.crops["min_visible"] * np.maximum(area, 1e-9)
        return clipped[keep].astype(np.float32)

    def __getitem__(self, k: int) -> dict:
        window = self._window(k)
        rgb = crop_image(read_rgb(self.split_dir / "images"
                                  / self.images[self.items[k][0]]["file_name"]),
                         window, self.crop_size)
        boxes = self._handles(k, window)
        labels = np.full(len(boxes), HOLDABLE, np.int64)
        return self._sample(rgb, boxes, labels, k, k + 1, rgb.shape[:2])

    def ground_truth(self) -> COCO:
        """The crops (at their unjittered windows when the set has no jitter) as a COCO set."""
        size = self.crop_size
        images, annotations = [], []
        for k in range(len(self)):
            images.append({"id": k + 1, "width": size, "height": size, "file_name": f"{k}.png"})
            for box in self._handles(k, self._window(k)):
                w, h = (float(v) for v in box[2:] - box[:2])
                annotations.append({"id": len(annotations) + 1, "image_id": k + 1,
                                    "category_id": HOLDABLE, "iscrowd": 0, "area": w * h,
                                    "bbox": [float(box[0]), float(box[1]), w, h]})
        gt = COCO()
        gt.dataset = {"images": images, "annotations": annotations,
                      "categories": [{"id": HOLDABLE, "name": "holdable"},
                                     {"id": MOVABLE, "name": "movable"}]}
        with contextlib.redirect_stdout(io.StringIO()):
            gt.createIndex()
        return gt


def collate_detection(items: list[dict]) -> dict:
    """images (B, 3, H, W); targets: a list of {labels, boxes}; image_ids (B,); orig_sizes."""
    return {"images": torch.stack([it["image"] for it in items]),
            "targets": [{"labels": it["labels"], "boxes": it["boxes"]} for it in items],
            "image_ids": torch.tensor([it["image_id"] for it in items]),
            "orig_sizes": torch.stack([it["orig_size"] for it in items])}


class JoinedDetectionSet(ConcatDataset):
    """The training images of several COCO sets as one (each keeps its own augmentation
    seed); `set_epoch` reaches every member."""

    def __init__(self, members: Sequence[Dataset]):
        super().__init__(members)
        self.annotation_file = " + ".join(str(m.annotation_file) for m in members)

    def set_epoch(self, epoch: int) -> None:
        for member in self.datasets:
            member.set_epoch(epoch)


class DetectionDataModule(pl.LightningDataModule):
    """Train / val COCO sets of a built dataset (`dataset`: its root or manifest.json); with
    `crops` (a `PartCropDataset` config) its part crops instead, for the handle detector
    (square `image_size`; the val crops without jitter). `more_datasets`: more roots whose
    train split joins the training images (e.g. procedural objects beside real ones); the val
    split, which picks the best checkpoint, stays `dataset`'s."""

    def __init__(self, dataset: str | os.PathLike, image_size: tuple[int, int] = (256, 192),
                 batch_size: int = 8, num_workers: int = 0, seed: int = 0,
                 augment: Mapping | None = None, train_split: str = "train",
                 val_split: str = "val", crops: Mapping | None = None,
                 more_datasets: Sequence[str | os.PathLike] = ()):
        super().__init__()
        self.dirs = {split: coco_split_dir(dataset, split) for split in (train_split, val_split)}
        self.more_train = [coco_split_dir(root, train_split) for root in more_datasets or ()]
        self.splits = (train_split, val_split)
        self.image_size = tuple(int(s) for s in image_size)
        self.batch_size, self.num_workers, self.seed = batch_size, num_workers, seed
        self.augment = dict(augment or {})
        self.crops = dict(crops) if crops else None
        if self.crops is not None and self.image_size[0] != self.image_size[1]:
            raise ValueError(f"part crops are square: image_size {self.image_size} must have "
                             "equal sides")
        self.train_set: CocoDetectionDataset | None = None
        self.val_set: CocoDetectionDataset | None = None

    def setup(self, stage: str | None = None) -> None:
        if self.train_set is not None:
            return
        train, val = self.splits
        sources = [self.dirs[train], *self.more_train]
        if self.crops is None:
            members = [CocoDetectionDataset(d, self.image_size, self.augment,
                                            self.seed + MEMBER_SEED_STEP * i)
                       for i, d in enumerate(sources)]
            self.val_set = CocoDetectionDataset(self.dirs[val], self.image_size, None, self.seed)
        else:
            size, fixed = self.image_size[0], {**self.crops, "shift": 0.0, "scale": 0.0}
            members = [PartCropDataset(d, size, self.crops, self.augment,
                                       self.seed + MEMBER_SEED_STEP * i)
                       for i, d in enumerate(sources)]
            self.val_set = PartCropDataset(self.dirs[val], size, fixed, None, self.seed)
        self.train_set = members[0] if len(members) == 1 else JoinedDetectionSet(members)
        for ds in (self.train_set, self.val_set):
            if len(ds) == 0:
                raise ValueError(f"{ds.annotation_file} has no "
                                 + ("movable parts to crop" if self.crops else "images"))

    def _loader(self, ds: Dataset, train: bool) -> DataLoader:
        """Training: shuffled, and workers start anew each epoch with the dataset's current
        epoch (its augmentation draws; persistent ones would keep the first epoch's copy)."""
        return DataLoader(ds, batch_size=self.batch_size, shuffle=train,
                          num_workers=self.num_workers, collate_fn=collate_detection,
                          persistent_workers=self.num_workers > 0 and not train)

    def train_dataloader(self) -> DataLoader:
        return self._loader(self.train_set, train=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader(self.val_set, train=False)
