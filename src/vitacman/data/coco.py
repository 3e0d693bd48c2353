"""COCO instance-segmentation export of view samples: PNG images + annotation json per split.

Layout: ``<out_dir>/<split>/images/<file_name>`` and ``<out_dir>/<split>/annotations.json``;
``file_name`` is the sample id with "/" replaced by "__" plus ".png", relative to the images
folder (the usual COCO image root). Categories: ``holdable`` = 1, ``movable`` = 2.

Instances, per part k present in the view: a ``movable`` instance with mask
``(movable_image == k) | (holdable_image == k)`` (the handle belongs to its movable part, as in
the paper), and a ``holdable`` instance with mask ``holdable_image == k`` (all handles of part k
together: the images label handles by part). Each carries ``attributes`` {part_id: k,
object_id}, which pairs a handle with its part. Masks are RLE (`pycocotools.mask.encode`), bbox
[x, y, w, h] and area come from the mask, iscrowd is 0; instances with area < `min_area` are
left out, and with `movable_semantics` so are the parts of other classes and their handles
(their `attributes.semantic`: e.g. only the fronts, knobs and trays out of the movable class).
Image entries also carry sample_id, object_id and category.

Incremental builds: each shard job writes its own fragment (a complete COCO file, ids local to
it) with `CocoWriter(..., annotation_file=...)` and `merge_coco` renumbers the fragments of a
split into one file.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import cv2
import numpy as np
from pycocotools import mask as mask_util

from vitacman.data._atomic import write_bytes_atomic, write_json_atomic
from vitacman.data.schema import SPLITS, check_view, semantic_labels

HOLDABLE, MOVABLE = 1, 2
CATEGORIES = [
    {"id": HOLDABLE, "name": "holdable", "supercategory": "part"},
    {"id": MOVABLE, "name": "movable", "supercategory": "part"},
]
COCO_FIELDS = ("rgb", "movable_image", "holdable_image")


def image_file_name(sample_id: str) -> str:
    """The PNG file name of a sample: "obj_0003/v017" -> "obj_0003__v017.png"."""
    name = sample_id.replace("/", "__") + ".png"
    if "\\" in name or name.startswith("."):
        raise ValueError(f"view field 'sample_id': {sample_id!r} cannot name an image file")
    return name


def instance_masks(movable_image: np.ndarray, holdable_image: np.ndarray):
    """Yield (category_id, part_id k, mask (H, W) bool) for each part present, movable first."""
    present = np.union1d(np.flatnonzero(np.bincount(movable_image.ravel())),
                         np.flatnonzero(np.bincount(holdable_image.ravel())))
    for k in present[present > 0]:
        handle = holdable_image == k
        yield MOVABLE, int(k), (movable_image == k) | handle
        if handle.any():
            yield HOLDABLE, int(k), handle


def _mask_fields(category_id: int, mask: np.ndarray) -> dict:
    rle = mask_util.encode(np.asfortranarray(mask, dtype=np.uint8))
    return {
        "category_id": category_id,
        "segmentation": {"size": [int(s) for s in rle["size"]],
                         "counts": rle["counts"].decode("ascii")},
        "area": int(mask_util.area(rle)),
        "bbox": [float(x) for x in mask_util.toBbox(rle)],
        "iscrowd": 0,
    }


class CocoWriter:
    """Context manager collecting view samples of one split into a COCO annotation file.

    `add(sample)` writes the sample's PNG at once (atomically); the annotation file
    (default ``<out_dir>/<split>/annotations.json``) is written atomically on clean exit only.
    """

    def __init__(self, out_dir: str | os.PathLike, split: str, *,
                 annotation_file: str | os.PathLike | None = None, min_area: int = 1,
                 movable_semantics: Iterable[str] | None = None):
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
        self.split = split
        self.image_dir = Path(out_dir) / split / "images"
        self.annotation_file = Path(annotation_file or Path(out_dir) / split / "annotations.json")
        self.min_area = min_area
        self.movable_semantics = (None if movable_semantics is None
                                  else frozenset(map(str, movable_semantics)))
        self.images: list[dict] = []
        self.annotations: list[dict] = []
        self._names: set[str] = set()

    def __enter__(self) -> CocoWriter:
        return self

    def add(self, sample: Mapping) -> None:
        """Add one view sample (it needs the string fields and rgb, movable/holdable_image)."""
        check_view(sample, COCO_FIELDS)
        if sample["split"] != self.split:
            raise ValueError(
                f"view field 'split' is {sample['split']!r}, this writer is {self.split!r}"
            )
        file_name = image_file_name(sample["sample_id"])
        if file_name in self._names:
            raise ValueError(f"view field 'sample_id': image {file_name!r} is already in the set")
        ok, png = cv2.imencode(".png", np.ascontiguousarray(sample["rgb"][..., ::-1]))
        if not ok:
            raise RuntimeError(f"cv2 could not encode the PNG of {sample['sample_id']!r}")
        write_bytes_atomic(self.image_dir / file_name, png.tobytes())
        self._names.add(file_name)
        height, width = sample["rgb"].shape[:2]
        image_id = len(self.images) + 1
        self.images.append({"id": image_id, "file_name": file_name, "width": width,
                            "height": height, "sample_id": sample["sample_id"],
                            "object_id": sample["object_id"], "category": sample["category"]})
        semantics = semantic_labels(sample.get("part_semantic", np.zeros(0, "S1")))
        instances = instance_masks(sample["movable_image"], sample["holdable_image"])
        for category_id, k, mask in instances:
            semantic = semantics[k - 1] if k <= len(semantics) else None
            if self.movable_semantics is not None and semantic not in self.movable_semantics:
                continue
            attributes = {"part_id": k, "object_id": sample["object_id"]}
            if semantic is not None:
                attributes["semantic"] = semantic
            ann = {"id": len(self.annotations) + 1, "image_id": image_id,
                   **_mask_fields(category_id, mask), "attributes": attributes}
            if ann["area"] >= self.min_area:
                self.annotations.append(ann)

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            coco = _dataset(self.split, self.images, self.annotations)
            write_json_atomic(self.annotation_file, coco)


def export_coco(samples: Iterable[Mapping], out_dir: str | os.PathLike, split: str, *,
                annotation_file: str | os.PathLike | None = None, min_area: int = 1,
                movable_semantics: Iterable[str] | None = None) -> Path:
    """Write all `samples` (all of `split`) as a COCO set; return the annotation file path."""
    with CocoWriter(out_dir, split, annotation_file=annotation_file, min_area=min_area,
                    movable_semantics=movable_semantics) as writer:
        for sample in samples:
            writer.add(sample)
    return writer.annotation_file


def merge_coco(fragments: Iterable[str | os.PathLike], out_json: str | os.PathLike) -> Path:
    """Merge COCO fragments of one split into `out_json`, renumbering image and annotation ids
    from 1 in fragment order. Raises ValueError on a repeated image file or mixed splits."""
    images, annotations, names, splits = [], [], set(), set()
    for path in fragments:
        with open(path, encoding="utf-8") as f:
            fragment = json.load(f)
        if fragment.get("categories") != CATEGORIES:
            raise ValueError(f"{path}: categories differ from {CATEGORIES}")
        splits.add(fragment["info"]["split"])
        new_ids = {}
        for image in fragment["images"]:
            if image["file_name"] in names:
                raise ValueError(f"{path}: image {image['file_name']!r} is in an earlier fragment")
            names.add(image["file_name"])
            new_ids[image["id"]] = len(images) + 1
            images.append({**image, "id": new_ids[image["id"]]})
        for ann in fragment["annotations"]:
            image_id = new_ids[ann["image_id"]]
            annotations.append({**ann, "id": len(annotations) + 1, "image_id": image_id})
    if len(splits) != 1:
        raise ValueError(f"merge_coco needs fragments of exactly one split, got {sorted(splits)}")
    write_json_atomic(out_json, _dataset(splits.pop(), images, annotations))
    return Path(out_json)


def _dataset(split: str, images: list[dict], annotations: list[dict]) -> dict:
    return {
        "info": {"description": "vitacman detection set (holdable, movable parts)", "split": split},
        "images": images,
        "annotations": annotations,
        "categories": CATEGORIES,
    }
