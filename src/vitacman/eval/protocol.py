"""The direction benchmark's protocol: which (view, movable part) samples the main table scores.

The paper scores what its data holds: movable parts labelled from GAPartNet annotations, whose
movable classes are door, drawer and lid fronts, each detected with its handle (the inference
pipeline estimates a direction only for a movable mask paired with a holdable one), seen from
the front. Here every sample is classified once, by the first reason that applies, in this
order; "" puts it in the main table, any other reason in the stress set of that name:

  rack_or_tray          a rack or tray (PartNet-Mobility's labels; not a GAPartNet front)
  lever                 a hinge-handle lever (GAPartNet `hinge_handle`): its own joint, not a front
  other_part            any other part that is not a GAPartNet front (sliding doors, unlabelled)
  too_few_points        fewer than `min_points` of the part's points in the view's cloud
  no_visible_handle     no handle of the part passes the pairing rule of `vitacman.perception`
                        (a holdable mask of at least `min_handle_pixels` pixels that lies on the
                        part's mask by at least `pairing_min_ratio` of its area)
  grazing_or_back_view  the angle between the opening direction at the grasp point and the
                        direction from it to the camera is `max_view_angle_deg` or more: the front
                        is seen edge-on, at a grazing angle or from behind

The view angle is measured at the paper's grasp point (the movable region's centroid).
Camera frame: the camera sits at the origin.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from vitacman.perception.masks import ground_truth_instances
from vitacman.perception.pairing import pair_parts

MAIN = "main"
REASONS = ("rack_or_tray", "lever", "other_part", "too_few_points", "no_visible_handle",
           "grazing_or_back_view")
#: GAPartNet's movable front classes.
FRONTS = ("hinge_door", "slider_drawer", "hinge_lid", "slider_lid")


@dataclass(frozen=True)
class Protocol:
    """The main table's criteria (`eval.protocol` in conf/eval/direction.yaml)."""

    fronts: tuple[str, ...] = FRONTS
    levers: tuple[str, ...] = ("hinge_handle",)
    min_points: int = 50
    min_handle_pixels: int = 20
    pairing_min_ratio: float = 0.8
    max_view_angle_deg: float = 75.0

    def __post_init__(self) -> None:
        for name in ("fronts", "levers"):
            value = getattr(self, name)
            if isinstance(value, str) or not all(isinstance(v, str) for v in value):
                raise ValueError(f"eval.protocol.{name} must be a list of class names, got "
                                 f"{value!r}")
            object.__setattr__(self, name, tuple(value))
        for name, number in (("min_points", False), ("min_handle_pixels", False),
                             ("pairing_min_ratio", True), ("max_view_angle_deg", True)):
            value = getattr(self, name)
            kinds = (int, float) if number else (int,)
            if isinstance(value, bool) or not isinstance(value, kinds):
                raise ValueError(f"eval.protocol.{name} must be "
                                 f"{'a number' if number else 'an integer'}, got {value!r}")
        if self.min_points < 1 or self.min_handle_pixels < 1:
            raise ValueError("eval.protocol: min_points and min_handle_pixels must be >= 1")
        if not 0.0 < self.pairing_min_ratio <= 1.0:
            raise ValueError(f"eval.protocol.pairing_min_ratio must be in (0, 1], got "
                             f"{self.pairing_min_ratio}")
        if not 0.0 < self.max_view_angle_deg <= 180.0:
            raise ValueError(f"eval.protocol.max_view_angle_deg must be in (0, 180], got "
                             f"{self.max_view_angle_deg}")

    @classmethod
    def from_config(cls, cfg: dict) -> Protocol:
        """From `eval.protocol` (plain dict); ValueError naming an unknown key."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(cfg) - known)
        if unknown:
            raise ValueError(f"eval.protocol: unknown key(s) {unknown}; known: {sorted(known)}")
        return cls(**cfg)

    def reason(self, semantic: str, n_points: int, handle_visible: bool,
               view_angle_deg: float) -> str:
        """The stress set a sample belongs to, or "" for the main table (see the module)."""
        if semantic not in self.fronts:
            if is_rack_or_tray(semantic):
                return "rack_or_tray"
            return "lever" if semantic in self.levers else "other_part"
        if n_points < self.min_points:
            return "too_few_points"
        if not handle_visible:
            return "no_visible_handle"
        if not view_angle_deg < self.max_view_angle_deg:
            return "grazing_or_back_view"
        return ""


def is_rack_or_tray(semantic: str) -> bool:
    """PartNet-Mobility's rack and tray labels (`tray`, `translation_tray`, `rack`, ...)."""
    return "rack" in semantic or "tray" in semantic


def view_angle_deg(direction: np.ndarray, grasp_point: np.ndarray) -> float:
    """Angle (deg) between the opening direction (3,) at grasp_point (3,) and the direction from
    grasp_point to the camera at the origin: 0 when the part opens straight towards the camera,
    90 edge-on, above 90 from behind."""
    to_camera = -np.asarray(grasp_point, np.float64)
    d = np.asarray(direction, np.float64)
    cos = d @ to_camera / max(np.linalg.norm(d) * np.linalg.norm(to_camera), 1e-300)
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def paired_handle_pixels(movable_image: np.ndarray, holdable_image: np.ndarray,
                         min_pixels: int, min_ratio: float) -> dict[int, int]:
    """{part k: pixels of its handle} for every part whose handle the pairing rule accepts, on
    the view's part-id images (H, W) taken as ground-truth detections (instances under
    `min_pixels` are not detected)."""
    detections, part_ids = ground_truth_instances(movable_image, holdable_image, min_pixels)
    pairing = pair_parts(detections, min_ratio)
    return {int(part_ids[p.movable_index]): int(p.holdable_mask.sum())
            for p in pairing.pairs
            if p.holdable_index is not None and part_ids[p.holdable_index]
            == part_ids[p.movable_index]}
