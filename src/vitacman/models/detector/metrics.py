"""COCO metrics with pycocotools: AP@[.50:.95], AP50, AP75 and AP for small / medium / large
objects, overall and per category, for boxes ("bbox") or masks ("segm")."""

from __future__ import annotations

import contextlib
import io

from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

METRICS = ("mAP", "AP50", "AP75", "APs", "APm", "APl")


def coco_map(gt: COCO, results: list[dict], iou_type: str = "bbox",
             image_ids: list[int] | None = None) -> dict:
    """{"all": {metric: value}, "<category name>": {...}} with None where COCO has nothing to
    score (no ground truth of that area, or no results at all). `results` in COCO's result
    format (image_id, category_id, bbox [x, y, w, h] or segmentation, score)."""
    empty = {m: None for m in METRICS}
    categories = {c["id"]: c["name"] for c in gt.loadCats(gt.getCatIds())}
    if not results:
        return {"all": dict(empty), **{name: dict(empty) for name in categories.values()}}
    with contextlib.redirect_stdout(io.StringIO()):
        dt = gt.loadRes(results)
        out = {}
        for key, cat_ids in (("all", list(categories)),
                             *((name, [cid]) for cid, name in categories.items())):
            evaluator = COCOeval(gt, dt, iou_type)
            evaluator.params.catIds = cat_ids
            if image_ids is not None:
                evaluator.params.imgIds = list(image_ids)
            evaluator.evaluate()
            evaluator.accumulate()
            evaluator.summarize()
            out[key] = {m: (float(v) if v >= 0 else None)
                        for m, v in zip(METRICS, evaluator.stats[:6], strict=True)}
    return out


def object_category_map(gt: COCO, results: list[dict], iou_type: str = "bbox") -> dict:
    """{object category: coco_map over the images of that category}, from the `category` each
    image of the builder's COCO export records (images without one are left out): where the
    detector generalises and where it does not."""
    groups: dict[str, list[int]] = {}
    for image in gt.dataset["images"]:
        if image.get("category"):
            groups.setdefault(image["category"], []).append(image["id"])
    return {name: coco_map(gt, results, iou_type, ids) for name, ids in sorted(groups.items())}


def detections_to_results(detections, image_id: int) -> list[dict]:
    """COCO result entries ([x, y, w, h] boxes) of one image's `Detections`."""
    boxes = detections.boxes_xyxy
    return [{"image_id": int(image_id), "category_id": int(label),
             "bbox": [float(b[0]), float(b[1]), float(b[2] - b[0]), float(b[3] - b[1])],
             "score": float(score)}
            for b, label, score in zip(boxes, detections.labels, detections.scores, strict=True)]
