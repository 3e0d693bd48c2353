"""Box prompts instead of a trained detector: `vitacman-infer detector=prompts
detector.prompts=<file>`.

The file is in the COCO results format, a JSON list of
`{"bbox": [x, y, w, h], "category_id": 1 | 2, "score": s}` (1 = holdable, 2 = movable; `score`
optional, 1 by default), in pixels of the colour image as the sensor wrote it (x right, y
down, continuous coordinates: a box over pixel columns 0..9 has x = 0, w = 10). The pipeline
runs on the undistorted colour image, so each box is mapped there through the colour camera's
distortion (the box around its mapped outline). The boxes then go to the mask stage, the
pairing, the grasps and the directions as a detector's would.

`labelme_to_prompts` converts a LabelMe file (rectangles labelled `holdable` / `movable`):
`python -m vitacman.perception.prompts capture.json > prompts.json`.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from vitacman.perception.detections import LABEL_NAMES, MOVABLE, Detections

CATEGORY_OF_NAME = {name: cid for cid, name in LABEL_NAMES.items()}


class PromptError(ValueError):
    """A prompts file that cannot be used; the message names the file (and entry)."""


def read_prompts(path: str | Path, image_size: tuple[int, int]) -> tuple[np.ndarray, ...]:
    """(boxes (K, 4) xyxy float32, labels (K,) int64, scores (K,) float32) from a prompts
    file, checked against the colour image's (H, W)."""
    path = Path(path)
    if not path.is_file():
        raise PromptError(f"{path}: prompts file not found")
    try:
        entries = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise PromptError(f"{path}: not a JSON file ({err})") from None
    if not isinstance(entries, list):
        raise PromptError(f"{path}: expected a JSON list of {{bbox, category_id, score}}, got "
                          f"{type(entries).__name__}")
    if not entries:
        raise PromptError(f"{path}: no boxes: draw at least one movable part (category_id 2)")
    H, W = image_size
    boxes, labels, scores = [], [], []
    for i, entry in enumerate(entries):
        where = f"{path}: entry {i}"
        if not isinstance(entry, dict) or "bbox" not in entry or "category_id" not in entry:
            raise PromptError(f"{where}: needs 'bbox' [x, y, w, h] and 'category_id'")
        bbox = entry["bbox"]
        if (not isinstance(bbox, list) or len(bbox) != 4
                or not all(isinstance(v, int | float) and math.isfinite(v) for v in bbox)):
            raise PromptError(f"{where}: bbox must be 4 finite numbers [x, y, w, h], got {bbox!r}")
        x, y, w, h = (float(v) for v in bbox)
        if w <= 0 or h <= 0:
            raise PromptError(f"{where}: bbox {bbox} has no area (w and h must be > 0)")
        if x < 0 or y < 0 or x + w > W or y + h > H:
            raise PromptError(f"{where}: bbox {bbox} reaches outside the {W}x{H} colour image")
        category = entry["category_id"]
        if category not in LABEL_NAMES or isinstance(category, bool):
            raise PromptError(f"{where}: category_id {category!r}; use 1 (holdable) or "
                              "2 (movable)")
        score = entry.get("score", 1.0)
        if not isinstance(score, int | float) or not 0.0 <= float(score) <= 1.0:
            raise PromptError(f"{where}: score must be a number in [0, 1], got {score!r}")
        boxes.append((x, y, x + w, y + h))
        labels.append(int(category))
        scores.append(float(score))
    if MOVABLE not in labels:
        raise PromptError(f"{path}: no movable part (category_id 2): a handle alone gives no "
                          "direction")
    return (np.array(boxes, np.float32), np.array(labels, np.int64),
            np.array(scores, np.float32))


def undistorted_boxes(boxes_xyxy: np.ndarray, K: np.ndarray, distortion: np.ndarray,
                      image_size: tuple[int, int]) -> np.ndarray:
    """Boxes (K, 4) of the raw colour image -> boxes of the undistorted one (same camera
    matrix): the bounds of each box's outline (16 points a side) mapped through the distortion,
    clipped to the image."""
    import cv2

    if not np.any(distortion):
        return boxes_xyxy.astype(np.float32)
    t = np.linspace(0.0, 1.0, 16)
    out = []
    for x0, y0, x1, y1 in boxes_xyxy.astype(np.float64):
        xs, ys = x0 + t * (x1 - x0), y0 + t * (y1 - y0)
        outline = np.concatenate([np.c_[xs, np.full_like(xs, y0)], np.c_[xs, np.full_like(xs, y1)],
                                  np.c_[np.full_like(ys, x0), ys], np.c_[np.full_like(ys, x1), ys]])
        # OpenCV puts pixel centres at integers: continuous coordinates are shifted by 0.5
        mapped = cv2.undistortPoints((outline - 0.5)[:, None, :], K, distortion, P=K)[:, 0] + 0.5
        out.append((*mapped.min(0), *mapped.max(0)))
    H, W = image_size
    return np.clip(np.array(out, np.float64), 0, [W, H, W, H]).astype(np.float32)


class PromptDetector:
    """A detector that returns the prompts file's boxes: `predict(rgb) -> Detections`."""

    name = "prompts"

    def __init__(self, path: str | Path, image_size: tuple[int, int], K: np.ndarray | None = None,
                 distortion: np.ndarray | None = None):
        boxes, self.labels, self.scores = read_prompts(path, image_size)
        if K is not None and distortion is not None:
            boxes = undistorted_boxes(boxes, np.asarray(K, np.float64),
                                      np.asarray(distortion, np.float64), image_size)
        self.boxes, self.image_size, self.path = boxes, tuple(image_size), Path(path)

    def predict(self, rgb: np.ndarray) -> Detections:
        if rgb.shape[:2] != self.image_size:
            raise ValueError(f"{self.path}: prompts for a {self.image_size[1]}x"
                             f"{self.image_size[0]} image, got {rgb.shape[1]}x{rgb.shape[0]}")
        return Detections(self.boxes, self.labels, self.scores, self.image_size)


def labelme_to_prompts(labelme: dict) -> list[dict]:
    """A LabelMe file's rectangles labelled `holdable` / `movable` -> prompts entries."""
    out = []
    for i, shape in enumerate(labelme.get("shapes", [])):
        label = str(shape.get("label", "")).strip().lower()
        if shape.get("shape_type", "rectangle") != "rectangle":
            continue
        if label not in CATEGORY_OF_NAME:
            raise PromptError(f"LabelMe shape {i}: label {label!r}; use 'holdable' or 'movable'")
        (xa, ya), (xb, yb) = shape["points"][:2]
        x0, y0 = min(xa, xb), min(ya, yb)
        out.append({"bbox": [x0, y0, abs(xb - xa), abs(yb - ya)],
                    "category_id": CATEGORY_OF_NAME[label], "score": 1.0})
    return out


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m vitacman.perception.prompts <labelme.json> > prompts.json",
              file=sys.stderr)
        return 2
    try:
        prompts = labelme_to_prompts(json.loads(Path(args[0]).read_text()))
    except (OSError, json.JSONDecodeError, PromptError) as err:
        print(f"{args[0]}: {err}", file=sys.stderr)
        return 1
    print(json.dumps(prompts, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
