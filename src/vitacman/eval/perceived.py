"""End to end from the rendered view (`eval.perception`): the rollout's part masks from what the
robot sees instead of the simulator's part-id images.

On the view's colour and depth images alone: the detector's boxes (a `vitacman-train
model=detector` checkpoint; `ground_truth`: boxes from the part-id images, to isolate the mask
stage), the mask stage (`conf/mask/`: region, or SAM2 with a checkpoint), and the pairing of
each handle with its part. The matched pair's masks select the view's points (the same cloud,
points and normals the ground-truth rows use, so a paired difference between the rows is the
cost of the learned links alone); the grasp stage runs on the paired handle and every direction
method on the matched part.

Frames: the view's camera (OpenCV: x right, y down, z forward), metres; masks (H, W) bool in
the view's pixels.

A part's perception stops at its first hard failure, named by its link (the rollout does not
run): `detection` (no detected part's mask has IoU >= match_iou with the part's true mask),
`pairing` (the matched part has no handle paired with it), `grasp` (no grasp on the paired
handle). Soft failures let the rollout run and are blamed only if it fails: `pairing` (the paired
handle lies mostly off the part's true handle: under handle_overlap of its pixels), `grasp` (the
grasp point is farther than handle_tolerance from the part's true handle). `failed_link` names
the first failing link of any rollout record.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from vitacman.perception.grasp import GraspResult, select_grasp
from vitacman.perception.pairing import pair_parts

#: the links of the chain in order; a failed rollout is blamed on the first that failed
LINKS = ("view", "detection", "pairing", "grasp", "direction", "contact", "slip", "stuck",
         "step budget")
#: rollout failures of the contact (`vitacman.sim.tactile.close_on_surface`): the fingers closed
#: on no handle
CONTACT_FAILURES = ("no activated markers", "no stable contact", "no pinch")


@dataclass(frozen=True)
class PerceptionSettings:
    """match_iou: a detected part is the rolled-out part at this mask IoU; handle_overlap: a
    paired handle is the part's when this share of its pixels lies on the part's true handle;
    handle_tolerance: metres, a grasp point farther from the true handle is off it;
    min_pair_ratio: the pairing's accepted handle overlap (the inference pipeline's);
    direction_too_far_deg: a failed rollout that began farther off than this fails at the
    direction."""

    match_iou: float = 0.5
    handle_overlap: float = 0.5
    handle_tolerance: float = 0.015
    min_pair_ratio: float = 0.8
    direction_too_far_deg: float = 60.0

    def __post_init__(self) -> None:
        for name in ("match_iou", "handle_overlap", "min_pair_ratio"):
            if not 0.0 < getattr(self, name) <= 1.0:
                raise ValueError(f"eval.perception.{name} must be in (0, 1], got "
                                 f"{getattr(self, name)}")
        if self.handle_tolerance <= 0 or self.direction_too_far_deg <= 0:
            raise ValueError("eval.perception.handle_tolerance and direction_too_far_deg must "
                             "be positive")


@dataclass
class Perceived:
    """One part's perception on its view. movable, holdable (N,) bool over the view's points
    (None after a hard failure before them); grasp in the camera frame (None without one);
    reason: "<link>: why" of a hard failure, else ""; flag: "<link>: why" of a soft failure,
    else ""; iou: the matched mask's IoU with the part's (0 without a match); handle_overlap:
    the share of the paired handle's pixels on the part's true handle (NaN without one)."""

    movable: np.ndarray | None
    holdable: np.ndarray | None
    grasp: GraspResult | None
    reason: str
    flag: str = ""
    iou: float = 0.0
    handle_overlap: float = float("nan")


class Perception:
    """The detector and mask stage of `eval.perception` (conf/eval/rollout.yaml)."""

    def __init__(self, detector_cfg: Mapping, mask_cfg: Mapping, settings: PerceptionSettings):
        from vitacman.perception.masks import make_masker
        from vitacman.perception.pipeline import make_detector

        self.settings = settings
        self.detector_cfg = dict(detector_cfg)
        name = self.detector_cfg.get("name", "learned")
        if name not in ("learned", "ground_truth"):
            raise ValueError(f"eval.perception.detector.name must be learned or ground_truth, "
                             f"got {name!r}")
        self.detector = None if name == "ground_truth" else make_detector(self.detector_cfg)
        self.masker, self.mask_stage = make_masker(dict(mask_cfg))
        self.name = f"{name} boxes, {self.mask_stage}"

    def detect(self, view: Mapping):
        """Detections with masks on the view's colour and depth images."""
        rgb, depth = np.ascontiguousarray(view["rgb"]), np.asarray(view["depth"], np.float32)
        if self.detector is None:
            from vitacman.perception.masks import GroundTruthDetector

            detector = GroundTruthDetector(view["movable_image"], view["holdable_image"],
                                           int(self.detector_cfg.get("min_pixels", 1)))
        else:
            detector = self.detector
        return self.masker(rgb, depth, detector.predict(rgb))

    def perceive(self, view: Mapping, part_id: int, gripper, home, grasp_settings) -> Perceived:
        """The chain on one view for part `part_id` (>= 1) of its part-id images."""
        s = self.settings
        detections = self.detect(view)
        pairing = pair_parts(detections, s.min_pair_ratio)
        truth = np.asarray(view["movable_image"]) == part_id
        true_handle = np.asarray(view["holdable_image"]) == part_id
        masks = np.array([p.movable_mask for p in pairing.pairs], bool).reshape(-1, *truth.shape)
        inter = (masks & truth).sum((1, 2))
        ious = inter / np.maximum((masks | truth).sum((1, 2)), 1)
        if not len(ious) or ious.max() < s.match_iou:
            best = float(ious.max()) if len(ious) else 0.0
            parts = len({p.movable_index for p in pairing.pairs})
            return Perceived(None, None, None,
                             f"detection: no detected part matches (best mask IoU {best:.2f} "
                             f"< {s.match_iou:g}; {parts} detected)", iou=best)
        matched = pairing.pairs[int(ious.argmax())]
        iou = float(ious.max())
        v, u = np.asarray(view["pixels"]).T
        movable = matched.movable_mask[v, u]
        # the pairs of the matched part: the best-overlapping handle first (pair_parts' order)
        mine = [p for p in pairing.pairs if p.movable_index == matched.movable_index
                and p.holdable_mask is not None]
        if not mine:
            return Perceived(movable, None, None,
                             "pairing: no handle is paired with the detected part", iou=iou)
        handle_mask = mine[0].holdable_mask
        movable = movable | handle_mask[v, u]
        holdable = handle_mask[v, u]
        overlap = float((handle_mask & true_handle).sum() / max(handle_mask.sum(), 1))
        flag = ("" if overlap >= s.handle_overlap else
                f"pairing: {overlap:.0%} of the paired handle lies on the part's handle")
        if not holdable.any():
            return Perceived(movable, holdable, None, "grasp: the paired handle has no point "
                             "with a normal in the view's cloud", flag, iou, overlap)
        grasp = select_grasp(view["points"], view["normals"], movable, holdable, gripper, home,
                             grasp_settings)
        if not grasp.valid:
            return Perceived(movable, holdable, None, f"grasp: {grasp.reason}", flag, iou,
                             overlap)
        if not flag:
            flag = _off_handle(view, true_handle, grasp.grasp_point, s.handle_tolerance)
        return Perceived(movable, holdable, grasp, "", flag, iou, overlap)


def _off_handle(view: Mapping, true_handle: np.ndarray, point: np.ndarray,
                tolerance: float) -> str:
    """"grasp: ..." when `point` (3,) is farther than `tolerance` from every point of the
    part's true handle in the view's cloud, else ""."""
    v, u = np.asarray(view["pixels"]).T
    on_handle = np.asarray(view["points"], np.float64)[true_handle[v, u]]
    if not len(on_handle):
        return "grasp: the part's true handle has no point in the view's cloud"
    gap = float(np.sqrt(((on_handle - point) ** 2).sum(1).min()))
    return ("" if gap <= tolerance else
            f"grasp: the grasp point is {gap * 1e3:.0f} mm off the part's handle")


def failed_link(record: Mapping, direction_too_far_deg: float) -> str:
    """The first failing link of a rollout record ("" for a success): its hard failure's link,
    else its soft failure's (`perception_flag`), else the direction's when the rollout began
    more than direction_too_far_deg off, else the rollout's own (contact, slip, stuck, step
    budget)."""
    if record.get("success"):
        return ""
    reason = str(record.get("reason", ""))
    head = reason.split(":")[0]
    if "opening_fraction" not in record:  # never rolled out: the reason names its link
        return head if head in LINKS else "other"
    flag = str(record.get("perception_flag") or "")
    if flag:
        return flag.split(":")[0]
    if float(record.get("initial_error_deg", 0.0)) > direction_too_far_deg:
        return "direction"
    if head in CONTACT_FAILURES:
        return "contact"
    return head if head in LINKS else "other"
