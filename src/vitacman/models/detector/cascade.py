"""The two-stage (cascade) detector: movable parts from the part detector on the whole image,
handles from a second detector on a square crop around each movable part it found.

Handles are small in the whole image (at 256x192 their shorter side is ~5 px, under one cell
of the part detector's finest level) but fill a part's crop; they sit on the parts, so the
crops miss few of them. The handle detector is a `vitacman-train experiment=detector_handles`
checkpoint: a detector trained on the crops of `data.detection.PartCropDataset`, whose config
records the crops' `margin` (`model.net.part_crops`).

Per image: the part detector's movable detections (its holdable ones are dropped), and from
its `max_parts` best movable parts scoring at least `part_score_threshold`, the handle
detector's holdable detections mapped back to the image, each scored
`handle score * part score ** part_score_power` (default 0, the handle's own score: on
det120_512's val split it gave handle AP 0.213 against the product's 0.171), with NMS at
`nms_iou` across the overlapping crops (the movable parts keep the part detector's own NMS).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import torch

from vitacman.models.detector.box_ops import batched_nms
from vitacman.models.detector.predictor import Detector, load_detector, read_detector_checkpoint
from vitacman.perception.detections import HOLDABLE, MOVABLE, Detections
from vitacman.perception.part_crops import crop_image, crop_windows, from_crop

DEFAULT_CASCADE = {"max_parts": 10, "part_score_threshold": 0.05, "part_score_power": 0.0,
                   "nms_iou": 0.5, "crop_batch_size": 16}


class CascadeDetector:
    """`predict_batch(images) -> list[Detections]` like `Detector`, in two stages."""

    def __init__(self, parts: Detector, handles: Detector, margin: float,
                 settings: Mapping | None = None):
        if handles.net.image_size[0] != handles.net.image_size[1]:
            raise ValueError(f"the handle detector takes {handles.net.image_size}: part crops "
                             "are square")
        self.parts, self.handles, self.margin = parts, handles, float(margin)
        self.cascade = {**DEFAULT_CASCADE, **(settings or {})}
        unknown = set(self.cascade) - set(DEFAULT_CASCADE)
        if unknown:
            raise ValueError(f"unknown cascade settings {sorted(unknown)}; known "
                             f"{sorted(DEFAULT_CASCADE)}")

    @property
    def settings(self) -> dict:
        return {"parts": self.parts.settings, "handles": self.handles.settings,
                "margin": self.margin, **self.cascade}

    def _part_windows(self, dets: Detections) -> tuple[np.ndarray, np.ndarray]:
        """Windows (P, 4) and scores (P,) of the parts whose crops are searched for handles."""
        c = self.cascade
        keep = (dets.labels == MOVABLE) & (dets.scores >= float(c["part_score_threshold"]))
        order = np.argsort(-dets.scores[keep], kind="stable")[: int(c["max_parts"])]
        boxes, scores = dets.boxes_xyxy[keep][order], dets.scores[keep][order]
        return crop_windows(boxes, self.margin), scores

    def _handles_in_crops(self, crops: list[np.ndarray]) -> list[Detections]:
        n = int(self.cascade["crop_batch_size"])
        return [d for i in range(0, len(crops), n)
                for d in self.handles.predict_batch(crops[i:i + n])]

    def predict_batch(self, images: Sequence[np.ndarray]) -> list[Detections]:
        part_dets = self.parts.predict_batch(images)
        size = self.handles.net.image_size[0]
        windows, part_scores, owners, crops = [], [], [], []
        for i, (rgb, dets) in enumerate(zip(images, part_dets, strict=True)):
            w, s = self._part_windows(dets)
            windows.append(w)
            part_scores.append(s)
            owners += [i] * len(w)
            crops += [crop_image(rgb, window, size) for window in w]
        crop_dets = self._handles_in_crops(crops)
        windows, part_scores = np.concatenate(windows), np.concatenate(part_scores)
        power = float(self.cascade["part_score_power"])
        out = []
        for i, (rgb, dets) in enumerate(zip(images, part_dets, strict=True)):
            height, width = rgb.shape[:2]
            boxes, scores = [], []
            for k in np.flatnonzero(np.asarray(owners) == i):
                found = crop_dets[k].select(crop_dets[k].labels == HOLDABLE)
                xyxy = from_crop(found.boxes_xyxy, windows[k], size)
                boxes.append(np.clip(xyxy, 0, [width, height, width, height]))
                scores.append(found.scores * part_scores[k] ** power)
            boxes = np.concatenate([np.zeros((0, 4)), *boxes]).astype(np.float32)
            scores = np.concatenate([np.zeros(0), *scores]).astype(np.float32)
            wide = (boxes[:, 2:] - boxes[:, :2] > 0).all(1)       # crops cut at the image edge
            boxes, scores = boxes[wide], scores[wide]
            kept = batched_nms(torch.from_numpy(boxes), torch.from_numpy(scores),
                               torch.zeros(len(scores), dtype=torch.int64),
                               float(self.cascade["nms_iou"])).numpy()
            movable = dets.select(dets.labels == MOVABLE)
            out.append(Detections(np.concatenate([movable.boxes_xyxy, boxes[kept]]),
                                  np.concatenate([movable.labels, np.full(len(kept), HOLDABLE)]),
                                  np.concatenate([movable.scores, scores[kept]]),
                                  (height, width)))
        return out

    def predict(self, rgb: np.ndarray) -> Detections:
        return self.predict_batch([rgb])[0]


def crop_margin(handles_checkpoint: str | Path) -> float:
    """The part-crop margin recorded in a handle detector's checkpoint; ValueError when it was
    not trained on part crops."""
    config, _ = read_detector_checkpoint(handles_checkpoint)
    crops = config["net"].get("part_crops")
    if not crops or "margin" not in crops:
        raise ValueError(f"{handles_checkpoint}: not a handle detector trained on part crops "
                         "(no model.net.part_crops.margin; train one with "
                         "experiment=detector_handles)")
    return float(crops["margin"])


def load_cascade(parts_checkpoint: str | Path, handles_checkpoint: str | Path,
                 device: str | torch.device = "cpu", postprocess: Mapping | None = None,
                 settings: Mapping | None = None) -> CascadeDetector:
    """The cascade of two detector checkpoints; `postprocess` overrides both detectors'
    recorded settings (e.g. a low score threshold for COCO AP)."""
    margin = crop_margin(handles_checkpoint)
    return CascadeDetector(load_detector(parts_checkpoint, device, postprocess),
                           load_detector(handles_checkpoint, device, postprocess), margin,
                           settings)
