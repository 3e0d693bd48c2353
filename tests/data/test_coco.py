"""COCO export: pycocotools reads back every mask and box exactly, and scores the set at AP 1."""

import contextlib
import io

import cv2
import numpy as np
import pytest
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from vitacman.data import CATEGORIES, CocoWriter, export_coco, image_file_name, merge_coco

# pycocotools' annToMask trips a numpy 2 DeprecationWarning inside pycocotools itself.
pytestmark = pytest.mark.filterwarnings("ignore:__array__ implementation:DeprecationWarning")


def source_masks(sample):
    """(category name, part id) -> mask, by the convention in vitacman.data.coco."""
    masks = {}
    for k in range(1, len(sample["qpos"]) + 1):
        handle = sample["holdable_image"] == k
        part = (sample["movable_image"] == k) | handle
        if part.any():
            masks["movable", k] = part
        if handle.any():
            masks["holdable", k] = handle
    return masks


@pytest.fixture
def views(view):
    samples = [view(f"obj_{j // 2}/v{j:03d}", K=1 + j % 3, split="val") for j in range(5)]
    samples[3]["holdable_image"][:] = 0  # a view without handles
    samples[4]["movable_image"][:] = 0  # and one without any part: a negative image
    samples[4]["holdable_image"][:] = 0
    return samples


def check_against_sources(annotation_file, image_dir, samples):
    coco = COCO(str(annotation_file))
    assert coco.dataset["categories"] == CATEGORIES
    assert {c["name"]: c["id"] for c in coco.loadCats(coco.getCatIds())} == {
        "holdable": 1, "movable": 2}
    by_name = {img["file_name"]: img for img in coco.dataset["images"]}
    assert len(by_name) == len(samples)
    for sample in samples:
        img = by_name[image_file_name(sample["sample_id"])]
        assert (img["height"], img["width"]) == sample["rgb"].shape[:2]
        assert img["sample_id"] == sample["sample_id"]
        png = cv2.imread(str(image_dir / img["file_name"]), cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(png[..., ::-1], sample["rgb"])
        masks = source_masks(sample)
        anns = coco.loadAnns(coco.getAnnIds(imgIds=[img["id"]]))
        got = {(coco.cats[a["category_id"]]["name"], a["attributes"]["part_id"]): a for a in anns}
        assert got.keys() == masks.keys()
        for key, mask in masks.items():
            ann = got[key]
            np.testing.assert_array_equal(coco.annToMask(ann), mask.astype(np.uint8))
            vs, us = np.nonzero(mask)
            assert ann["bbox"] == [us.min(), vs.min(), us.max() - us.min() + 1,
                                   vs.max() - vs.min() + 1]
            assert ann["area"] == mask.sum() and ann["iscrowd"] == 0
            assert ann["attributes"]["object_id"] == sample["object_id"]
    return coco


def self_eval_ap(coco, iou_type):
    """COCOeval of the ground truth against itself as score-1 detections: AP@[.5:.95]."""
    dets = [{"image_id": a["image_id"], "category_id": a["category_id"], "score": 1.0,
             "segmentation": a["segmentation"], "bbox": a["bbox"]}
            for a in coco.dataset["annotations"]]
    with contextlib.redirect_stdout(io.StringIO()):
        ev = COCOeval(coco, coco.loadRes(dets), iou_type)
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    return ev.stats[0]


def test_export_round_trips_masks_boxes_and_images(views, tmp_path):
    ann_file = export_coco(views, tmp_path / "coco", "val")
    assert ann_file == tmp_path / "coco" / "val" / "annotations.json"
    coco = check_against_sources(ann_file, tmp_path / "coco" / "val" / "images", views)
    assert len(coco.dataset["annotations"]) == sum(len(source_masks(v)) for v in views)
    assert len(coco.getAnnIds(imgIds=[5])) == 0
    assert image_file_name("obj_0/v003") == "obj_0__v003.png"


def test_movable_mask_includes_the_handle(view, tmp_path):
    sample = view("obj/v0", K=1, split="train")
    outside = (sample["holdable_image"] == 1) & (sample["movable_image"] == 0)
    assert outside.any()  # the fixture's handle sticks out of the part
    coco = COCO(str(export_coco([sample], tmp_path, "train")))
    movable = coco.loadAnns(coco.getAnnIds(catIds=[2]))[0]
    assert coco.annToMask(movable)[outside].all()


@pytest.mark.parametrize("iou_type", ["bbox", "segm"])
def test_cocoeval_of_ground_truth_against_itself_is_perfect(views, tmp_path, iou_type):
    coco = COCO(str(export_coco(views, tmp_path, "val")))
    assert self_eval_ap(coco, iou_type) == pytest.approx(1.0)


def test_movable_semantics_keep_only_those_classes_and_their_handles(view, tmp_path):
    """The fixture's parts alternate hinge_door, slider_drawer: with only doors kept, part 2
    (a drawer) and its handle are not instances; every instance names its class."""
    sample = view("obj/v0", K=2, split="test")
    coco = COCO(str(export_coco([sample], tmp_path / "all", "test")))
    assert sorted((a["attributes"]["part_id"], a["attributes"]["semantic"])
                  for a in coco.dataset["annotations"]) == [
        (1, "hinge_door"), (1, "hinge_door"), (2, "slider_drawer"), (2, "slider_drawer")]
    doors = COCO(str(export_coco([sample], tmp_path / "doors", "test",
                                 movable_semantics=["hinge_door"])))
    assert sorted((a["category_id"], a["attributes"]["part_id"])
                  for a in doors.dataset["annotations"]) == [(1, 1), (2, 1)]


def test_min_area_drops_small_instances(view, tmp_path):
    sample = view("obj/v0", K=2, split="test")
    handle_area = int((sample["holdable_image"] == 1).sum())
    coco = COCO(str(export_coco([sample], tmp_path, "test", min_area=handle_area + 1)))
    cats = [a["category_id"] for a in coco.dataset["annotations"]]
    assert cats == [2, 2]  # both handles (20 px each) gone, both parts kept


def test_fragments_merge_with_unique_renumbered_ids(views, tmp_path):
    root, parts = tmp_path / "coco", tmp_path / "coco" / "val" / "parts"
    for s, chunk in enumerate([views[:2], views[2:4], views[4:]]):
        export_coco(chunk, root, "val", annotation_file=parts / f"shard_{s}.json")
    out = merge_coco(sorted(parts.glob("*.json")), root / "val" / "annotations.json")
    coco = check_against_sources(out, root / "val" / "images", views)
    image_ids = [img["id"] for img in coco.dataset["images"]]
    ann_ids = [a["id"] for a in coco.dataset["annotations"]]
    assert image_ids == list(range(1, 6)) and ann_ids == list(range(1, len(ann_ids) + 1))
    assert self_eval_ap(coco, "segm") == pytest.approx(1.0)
    with pytest.raises(ValueError, match="is in an earlier fragment"):
        merge_coco([parts / "shard_0.json"] * 2, tmp_path / "dup.json")


def test_wrong_split_bad_sample_or_exception_writes_no_annotation_file(view, tmp_path):
    with pytest.raises(ValueError, match="this writer is 'train'"):
        export_coco([view("obj/v0", split="val")], tmp_path, "train")
    bad = view("obj/v1", split="train")
    bad["movable_image"] = bad["movable_image"].astype(np.int32)
    with pytest.raises(ValueError, match="'movable_image' must have dtype int16"):
        export_coco([view("obj/v0", split="train"), bad], tmp_path, "train")
    with pytest.raises(ValueError, match="already in the set"), CocoWriter(tmp_path, "train") as w:
        w.add(view("obj/v0", split="train"))
        w.add(view("obj/v0", split="train"))
    assert not list(tmp_path.rglob("*.json")) and not list(tmp_path.rglob("*.tmp"))


def test_merge_refuses_mixed_splits(view, tmp_path):
    files = [export_coco([view(f"obj/v{j}", split=split)], tmp_path, split)
             for j, split in enumerate(["train", "val"])]
    with pytest.raises(ValueError, match="exactly one split"):
        merge_coco(files, tmp_path / "merged.json")
