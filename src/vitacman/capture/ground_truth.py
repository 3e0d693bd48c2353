"""Ground truth of a synthetic capture: part-id images and joints in the undistorted colour frame.

Written beside a synthetic capture (`vitacman.capture.synthetic`) so that the inference pipeline
can be checked against it, or run with ground-truth detections, masks and flow:

    ground_truth.json   {"frame": ..., "movable_ids": "gt_movable.png",
                         "holdable_ids": "gt_holdable.png",
                         "joints": [{"part_id": k, "type": "revolute" | "prismatic",
                                     "axis": [3], "origin": [3], "open_sign": +-1}, ...]}
    gt_movable.png      16-bit movable id k per pixel (0 = fixed or background)
    gt_holdable.png     16-bit holdable id k per pixel (a handle of part k; 0 = none)

Images are aligned with the undistorted colour image (same size and camera matrix as the
colour camera in the camera file); joint axes and origins are in the colour camera frame
(OpenCV, metres), opening along `open_sign` times the axis (revolute: right-hand rule).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from vitacman.capture.orbbec import CaptureError
from vitacman.data._atomic import write_bytes_atomic, write_json_atomic
from vitacman.geometry import apply_transform, joint_direction, joint_transform

FRAME = "undistorted colour camera (OpenCV: x right, y down, z forward), metres"


@dataclass(frozen=True)
class JointTruth:
    """One movable part's joint in the colour camera frame."""

    part_id: int
    type: str
    axis: np.ndarray
    origin: np.ndarray
    open_sign: int


@dataclass
class CaptureGroundTruth:
    """movable_ids, holdable_ids (H, W) int16 in the undistorted colour frame; joints by part."""

    movable_ids: np.ndarray
    holdable_ids: np.ndarray
    joints: dict[int, JointTruth]

    def part_under(self, mask: np.ndarray) -> int:
        """The movable id covering most of `mask` (H, W) bool (handles count for their part);
        0 when the mask lies on no movable part."""
        ids = np.maximum(self.movable_ids, self.holdable_ids)[np.asarray(mask, bool)]
        ids = ids[ids > 0]
        return int(np.bincount(ids).argmax()) if ids.size else 0

    def direction(self, part_id: int, point: np.ndarray) -> np.ndarray:
        """True opening direction (3,) of part k at a colour-frame point."""
        j = self.joints[part_id]
        return np.asarray(joint_direction(j.type, j.axis, j.origin,
                                          np.asarray(point, np.float64), float(j.open_sign)))

    def flow(self, part_id: int, points: np.ndarray, delta: float = 0.02) -> np.ndarray:
        """Displacement (N, 3) of colour-frame points when part k opens by `delta` (rad or m)."""
        j = self.joints[part_id]
        T = np.asarray(joint_transform(j.type, j.axis, j.origin, j.open_sign * float(delta)))
        points = np.asarray(points, np.float64)
        return apply_transform(T, points) - points


def _write_ids(path: Path, ids: np.ndarray) -> str:
    ok, data = cv2.imencode(".png", np.asarray(ids).astype(np.uint16))
    if not ok:
        raise CaptureError(f"{path}: could not encode the part-id image")
    write_bytes_atomic(path, data.tobytes())
    return path.name


def write_ground_truth(gt: CaptureGroundTruth, out_dir: str | Path, stem: str = "") -> Path:
    """Write ground_truth.json and its two part-id PNGs into out_dir; returns the JSON path."""
    out_dir = Path(out_dir)
    doc = {"frame": FRAME,
           "movable_ids": _write_ids(out_dir / f"{stem}gt_movable.png", gt.movable_ids),
           "holdable_ids": _write_ids(out_dir / f"{stem}gt_holdable.png", gt.holdable_ids),
           "joints": [{"part_id": j.part_id, "type": j.type,
                       "axis": np.asarray(j.axis, float).tolist(),
                       "origin": np.asarray(j.origin, float).tolist(),
                       "open_sign": int(j.open_sign)} for j in gt.joints.values()]}
    return write_json_atomic(out_dir / f"{stem}ground_truth.json", doc)


def _read_ids(path: Path, json_path: Path) -> np.ndarray:
    if not path.is_file():
        raise CaptureError(f"{path}: file not found (named by {json_path})")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None or image.ndim != 2 or image.dtype != np.uint16:
        raise CaptureError(f"{path}: not a 16-bit single-channel part-id image")
    return image.astype(np.int16)


def read_ground_truth(path: str | Path) -> CaptureGroundTruth:
    """Read ground_truth.json (and the part-id images it names, relative to it)."""
    path = Path(path)
    if not path.is_file():
        raise CaptureError(f"{path}: file not found")
    try:
        doc = json.loads(path.read_text())
        movable = _read_ids(path.parent / doc["movable_ids"], path)
        holdable = _read_ids(path.parent / doc["holdable_ids"], path)
        joints = {int(j["part_id"]): JointTruth(int(j["part_id"]), str(j["type"]),
                                                np.asarray(j["axis"], np.float64),
                                                np.asarray(j["origin"], np.float64),
                                                int(j["open_sign"]))
                  for j in doc["joints"]}
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as err:
        if isinstance(err, CaptureError):
            raise
        raise CaptureError(f"{path}: not a ground-truth file ({type(err).__name__}: {err})"
                           ) from None
    if movable.shape != holdable.shape:
        raise CaptureError(f"{path}: part-id images disagree in size ({movable.shape} vs "
                           f"{holdable.shape})")
    return CaptureGroundTruth(movable, holdable, joints)
