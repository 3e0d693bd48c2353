"""`vitacman-eval eval=detection`: COCO evaluation of a trained part detector on a held-out split.

Every image of `<dataset>/coco/<split>/` is run through `load_detector(eval.checkpoint)` with
the score threshold `eval.score_threshold` (low, as COCO AP wants the whole precision-recall
curve), or with `eval.handle_checkpoint` through the two-stage detector
(`models.detector.cascade`: movable parts from `eval.checkpoint`, handles from the handle
detector on their crops, `eval.cascade` its settings); boxes are scored with pycocotools
(AP@[.50:.95], AP50, AP75, APs, APm, APl) over both classes and per class, and the boxes also
on the images of each object category (dishwasher, door, ...) on their own. Masks are scored
the same way ("segm") when `eval.mask_stage` is true: the detections scoring at least
`eval.mask_score_threshold` go through the mask stage of `eval.mask`
(`vitacman.perception.masks.make_masker`: SAM2 with a local checkpoint, else the depth/colour
region), with each view's depth read from the dataset's shards by sample id; otherwise the
table says masks were not evaluated.

Outputs in the run directory: `results.json` (the metrics, counts, settings, seconds per
image), `metrics.csv`, `table.md` (the paper's layout), `detections.json` (COCO results format)
and `predictions.png` (a grid of test images with the predicted boxes above
`eval.grid_score_threshold`: holdable orange, movable blue; ground truth thin white).
"""

from __future__ import annotations

import contextlib
import csv
import io
import time
from pathlib import Path

import cv2
import numpy as np
from pycocotools import mask as mask_util
from pycocotools.coco import COCO
from tqdm import tqdm

from vitacman.data._atomic import write_bytes_atomic, write_json_atomic
from vitacman.data.detection import coco_split_dir, read_rgb
from vitacman.models.detector.cascade import load_cascade
from vitacman.models.detector.metrics import (
    METRICS,
    coco_map,
    detections_to_results,
    object_category_map,
)
from vitacman.models.detector.predictor import load_detector
from vitacman.perception.detections import HOLDABLE, Detections

COLORS = {HOLDABLE: (255, 140, 0), 2: (40, 120, 255)}  # RGB per label
PAPER = {"mAP": 0.86, "AP50": 0.97, "AP75": 0.94, "APs": 0.66, "APm": 0.86, "APl": 0.94}


def detection_results(detections: Detections, image_id: int) -> list[dict]:
    """COCO results of one image; with RLE `segmentation` when the detections carry masks."""
    results = detections_to_results(detections, image_id)
    if detections.masks is not None:
        for entry, mask in zip(results, detections.masks, strict=True):
            rle = mask_util.encode(np.asfortranarray(mask.astype(np.uint8)))
            entry["segmentation"] = {"size": list(rle["size"]),
                                     "counts": rle["counts"].decode("ascii")}
    return results


class DepthLookup:
    """The stored depth (H, W) float32 metres of a view, by sample id, from the shards of the
    dataset whose COCO set is evaluated."""

    def __init__(self, dataset: Path, split: str):
        from vitacman.data.datamodule import find_manifest
        from vitacman.data.shards import ViewDataset

        self.views = ViewDataset(find_manifest(dataset), fields=("depth",), split=split)
        self.index = {e["sample_id"]: i for i, e in enumerate(self.views.entries)}

    def __call__(self, sample_id: str) -> np.ndarray:
        if sample_id not in self.index:
            raise ValueError(f"view {sample_id!r} of the COCO set is not in the shards")
        return self.views[self.index[sample_id]]["depth"]


def images_of_categories(gt: COCO, categories: list[str], source: Path) -> COCO:
    """The ground truth cut to the images of these object categories (their `category`) and
    their annotations; ValueError naming the split's categories when one has no image."""
    have = {im.get("category") for im in gt.dataset["images"]}
    missing = sorted(set(categories) - have)
    if missing:
        raise ValueError(f"eval.categories: {missing} have no image in {source} (its "
                         f"categories: {sorted(c for c in have if c)})")
    images = [im for im in gt.dataset["images"] if im.get("category") in categories]
    ids = {im["id"] for im in images}
    cut = COCO()
    cut.dataset = {**gt.dataset, "images": images,
                   "annotations": [a for a in gt.dataset["annotations"] if a["image_id"] in ids]}
    with contextlib.redirect_stdout(io.StringIO()):
        cut.createIndex()
    return cut


def run_detector(detector, split_dir: Path, gt: COCO, batch_size: int, progress: bool,
                 masker=None, depth: DepthLookup | None = None,
                 mask_score_threshold: float = 0.3) -> tuple[list[dict], list[dict],
                                                             dict[int, Detections], float]:
    """Box results and mask results (empty without a masker) of every image, the Detections
    per image id, and seconds per image."""
    image_ids = sorted(gt.getImgIds())
    results, mask_results, per_image = [], [], {}
    start = time.perf_counter()
    batches = [image_ids[i:i + batch_size] for i in range(0, len(image_ids), batch_size)]
    for ids in tqdm(batches, desc="detection eval", unit="batch", disable=not progress):
        images = [read_rgb(split_dir / "images" / gt.imgs[i]["file_name"]) for i in ids]
        for image_id, rgb, dets in zip(ids, images, detector.predict_batch(images), strict=True):
            per_image[image_id] = dets
            results += detection_results(dets, image_id)
            if masker is not None:
                kept = dets.select(dets.scores >= mask_score_threshold)
                masked = masker(rgb, depth(gt.imgs[image_id]["sample_id"]), kept)
                mask_results += detection_results(masked, image_id)
    return results, mask_results, per_image, (time.perf_counter() - start) / max(1, len(image_ids))


def _cell(value: float | None) -> str:
    return "–" if value is None else f"{value:.3f}"


def markdown_table(metrics: dict) -> str:
    """Rows per (boxes | masks, all | class), the paper's six columns; the paper's figure row."""
    header = ["| | " + " | ".join(f"**{m}**" for m in METRICS) + " |",
              "|---|" + "---|" * len(METRICS)]
    lines = [f"### Detection on the {metrics['split']!r} split ({metrics['images']} images, "
             f"{metrics['detections']} detections)", "", *header,
             "| paper (boxes, all) | " + " | ".join(f"{PAPER[m]:.2f}" for m in METRICS) + " |"]
    for iou_type, label in (("bbox", "boxes"), ("segm", "masks")):
        if metrics.get(iou_type) is None:
            continue
        for group, values in metrics[iou_type].items():
            lines.append(f"| {label}, {group} | " + " | ".join(_cell(values[m]) for m in METRICS)
                         + " |")
    if metrics.get("segm") is None:
        lines += ["", "Masks: not evaluated (no mask stage ran: eval.mask_stage=true runs one)."]
    else:
        lines += ["", f"Masks: {metrics['mask_stage']}, on detections scoring at least "
                  f"{metrics['mask_score_threshold']}."]
    by_object = metrics.get("bbox_by_object_category") or {}
    if by_object:
        lines += ["", "Boxes by object category:", "", *header]
        lines += [f"| {category}, {group} | " + " | ".join(_cell(values[m]) for m in METRICS)
                  + " |" for category, groups in by_object.items()
                  for group, values in groups.items()]
    return "\n".join(lines) + "\n"


def metrics_csv(metrics: dict) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(["iou_type", "class", *METRICS])
    rows = [(iou_type, group, values) for iou_type in ("bbox", "segm")
            for group, values in (metrics.get(iou_type) or {}).items()]
    rows += [("bbox", f"{category}/{group}", values) for category, groups in
             (metrics.get("bbox_by_object_category") or {}).items()
             for group, values in groups.items()]
    for iou_type, group, values in rows:
        writer.writerow([iou_type, group, *("" if values[m] is None else f"{values[m]:.6f}"
                                            for m in METRICS)])
    return buf.getvalue()


def prediction_grid(split_dir: Path, gt: COCO, per_image: dict[int, Detections],
                    n_images: int, score_threshold: float, columns: int = 4) -> np.ndarray:
    """(rows * H, columns * W, 3) uint8 tiles of evenly spaced test images with their ground
    truth (thin white) and predicted boxes scoring at least `score_threshold`."""
    ids = sorted(per_image)
    picks = [ids[int(i)] for i in np.linspace(0, len(ids) - 1, min(n_images, len(ids)))]
    tiles = []
    for image_id in picks:
        path = split_dir / "images" / gt.imgs[image_id]["file_name"]
        image = np.ascontiguousarray(read_rgb(path))
        for ann in gt.imgToAnns[image_id]:
            x, y, w, h = ann["bbox"]
            cv2.rectangle(image, (round(x), round(y)), (round(x + w), round(y + h)),
                          (255, 255, 255), 1)
        dets = per_image[image_id]
        for box, label, score in zip(dets.boxes_xyxy, dets.labels, dets.scores, strict=True):
            if score < score_threshold:
                continue
            x0, y0, x1, y1 = (round(float(v)) for v in box)
            cv2.rectangle(image, (x0, y0), (x1, y1), COLORS[int(label)], 2)
            cv2.putText(image, f"{score:.2f}", (x0 + 2, max(10, y0 + 10)),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.35, COLORS[int(label)], 1, cv2.LINE_AA)
        tiles.append(image)
    height = max(t.shape[0] for t in tiles)
    width = max(t.shape[1] for t in tiles)
    rows = -(-len(tiles) // columns)
    grid = np.zeros((rows * height, columns * width, 3), np.uint8)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, columns)
        grid[r * height:r * height + tile.shape[0], c * width:c * width + tile.shape[1]] = tile
    return grid


def evaluate_detector(checkpoint: Path, dataset: Path, split: str, *, score_threshold: float,
                      batch_size: int = 8, progress: bool = True, device: str = "cpu",
                      mask: dict | None = None, mask_score_threshold: float = 0.3,
                      handle_checkpoint: Path | None = None, cascade: dict | None = None,
                      hflip_tta: bool | None = None, categories: list[str] | None = None
                      ) -> tuple[dict, list[dict], dict, COCO, Path]:
    """(results.json content, COCO box results, Detections per image, the ground truth, the
    split folder); `categories`: only the images of these object categories; `mask`: a `mask`
    group config to score masks too (None: boxes only); `handle_checkpoint`: the handle
    detector of the two-stage detector (`cascade`: its settings), `checkpoint` then gives the
    movable parts; `hflip_tta`: every detector also sees the mirrored images
    (`models.detector.predictor`; None: as each checkpoint records)."""
    split_dir = coco_split_dir(dataset, split)
    with contextlib.redirect_stdout(io.StringIO()):
        gt = COCO(str(split_dir / "annotations.json"))
    if not gt.getImgIds():
        raise ValueError(f"{split_dir / 'annotations.json'} has no images")
    if categories is not None:
        gt = images_of_categories(gt, categories, split_dir / "annotations.json")
    low = {"score_threshold": score_threshold}
    if hflip_tta is not None:
        low["hflip_tta"] = bool(hflip_tta)
    if handle_checkpoint is None:
        detector = load_detector(checkpoint, device, low)
    else:
        detector = load_cascade(checkpoint, handle_checkpoint, device, low, cascade)
    masker, description, depth = None, None, None
    if mask is not None:
        from vitacman.perception.masks import make_masker

        masker, description = make_masker(mask)
        depth = DepthLookup(dataset, split)
    results, mask_results, per_image, seconds = run_detector(
        detector, split_dir, gt, batch_size, progress, masker, depth, mask_score_threshold)
    metrics = {"bbox": coco_map(gt, results, "bbox"),
               "segm": coco_map(gt, mask_results, "segm") if masker is not None else None,
               "bbox_by_object_category": object_category_map(gt, results, "bbox"),
               "mask_stage": description, "mask_score_threshold": mask_score_threshold}
    summary = {"checkpoint": str(checkpoint),
               "handle_checkpoint": None if handle_checkpoint is None else str(handle_checkpoint),
               "dataset": str(dataset), "split": split, "categories": categories,
               "images": len(per_image), "annotations": len(gt.getAnnIds()),
               "detections": len(results), "score_threshold": score_threshold,
               "postprocess": detector.settings, "seconds_per_image": seconds, **metrics}
    return summary, results, per_image, gt, split_dir


def run_eval(cfg, out_dir: Path) -> str:
    """`vitacman-eval eval=detection`: evaluate, write the outputs, log; the table + paths."""
    from hydra.utils import instantiate

    e = cfg.eval
    if not e.get("checkpoint"):
        raise ValueError("eval.checkpoint is not set: pass eval.checkpoint=<run>/checkpoints/"
                         "best.ckpt (or model.pt) of a vitacman-train detector run")
    from omegaconf import OmegaConf

    mask = OmegaConf.to_container(e.mask, resolve=True) if e.mask_stage else None
    handles = Path(e.handle_checkpoint) if e.get("handle_checkpoint") else None
    summary, results, per_image, gt, split_dir = evaluate_detector(
        Path(e.checkpoint), Path(e.dataset), e.split,
        score_threshold=float(e.score_threshold), batch_size=int(e.batch_size),
        progress=bool(e.progress), device=str(e.device), mask=mask,
        mask_score_threshold=float(e.mask_score_threshold), handle_checkpoint=handles,
        cascade=OmegaConf.to_container(e.cascade, resolve=True) if e.get("cascade") else None,
        hflip_tta=e.get("hflip_tta"),
        categories=list(e.categories) if e.get("categories") is not None else None)
    out_dir = Path(out_dir)
    table = markdown_table(summary)
    paths = [write_json_atomic(out_dir / "results.json", summary),
             write_bytes_atomic(out_dir / "metrics.csv", metrics_csv(summary).encode()),
             write_bytes_atomic(out_dir / "table.md", table.encode()),
             write_json_atomic(out_dir / "detections.json", results)]
    grid = prediction_grid(split_dir, gt, per_image, int(e.grid_images),
                           float(e.grid_score_threshold))
    ok, png = cv2.imencode(".png", grid[..., ::-1])
    if not ok:
        raise RuntimeError("cv2 could not encode the prediction grid")
    paths.append(write_bytes_atomic(out_dir / "predictions.png", png.tobytes()))
    flat = {f"detection/{t}/{g}/{m}": v for t in ("bbox", "segm")
            for g, values in (summary[t] or {}).items() for m, v in values.items()
            if v is not None}
    for logger in (instantiate(c) for c in (cfg.get("logger") or {}).values()):
        logger.log_metrics(flat)
        logger.save()
    return (table + f"\nvitacman-eval: {summary['images']} images, "
            f"{summary['seconds_per_image'] * 1000:.0f} ms per image; outputs in {out_dir}: "
            + ", ".join(p.name for p in paths))
