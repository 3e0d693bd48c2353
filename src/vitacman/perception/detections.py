"""What a part detector returns for one image: the contract between the detector
(`vitacman.models.detector`) and the mask, pairing and inference stages (`vitacman.perception`).

Boxes are in pixels of the image the detector saw, (x0, y0, x1, y1) with x right and y down,
continuous coordinates (a box covering pixel columns 0..9 is x0=0, x1=10). Labels follow the
COCO export of the dataset builder: 1 = holdable (handle), 2 = movable.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

HOLDABLE, MOVABLE = 1, 2
LABEL_NAMES = {HOLDABLE: "holdable", MOVABLE: "movable"}


@dataclass(frozen=True)
class Detections:
    """K detections of one (H, W) image; `masks` (K, H, W) bool once a mask stage has run."""

    boxes_xyxy: np.ndarray                  # (K, 4) float32, pixels
    labels: np.ndarray                      # (K,) int64 in {HOLDABLE, MOVABLE}
    scores: np.ndarray                      # (K,) float32 in [0, 1]
    image_size: tuple[int, int]             # (H, W)
    masks: np.ndarray | None = field(default=None)

    def __post_init__(self) -> None:
        k = len(self.labels)
        if self.boxes_xyxy.shape != (k, 4) or self.scores.shape != (k,):
            raise ValueError(f"Detections: boxes {self.boxes_xyxy.shape}, labels ({k},), "
                             f"scores {self.scores.shape} disagree")
        bad = ~np.isin(self.labels, list(LABEL_NAMES))
        if bad.any():
            raise ValueError(f"Detections: unknown labels {np.unique(self.labels[bad])}; "
                             f"known {LABEL_NAMES}")
        if self.masks is not None and self.masks.shape != (k, *self.image_size):
            raise ValueError(f"Detections: masks {self.masks.shape} for {k} boxes on an image "
                             f"of size {self.image_size}")

    def __len__(self) -> int:
        return len(self.labels)

    def select(self, keep: np.ndarray) -> Detections:
        """The detections at the boolean mask or indices `keep`."""
        return Detections(self.boxes_xyxy[keep], self.labels[keep], self.scores[keep],
                          self.image_size, None if self.masks is None else self.masks[keep])

    def with_masks(self, masks: np.ndarray) -> Detections:
        return Detections(self.boxes_xyxy, self.labels, self.scores, self.image_size,
                          np.asarray(masks, bool))

    @staticmethod
    def empty(image_size: tuple[int, int]) -> Detections:
        return Detections(np.zeros((0, 4), np.float32), np.zeros(0, np.int64),
                          np.zeros(0, np.float32), image_size)
