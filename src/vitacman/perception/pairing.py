"""Holdable <-> movable pairing (paper, "Movable and Holdable Part Segmentation").

Each holdable mask is paired with the movable mask it intersects most; the pair is accepted
when that intersection covers at least `min_ratio` of the holdable area (a handle lies on its
part). Movable parts that no handle is paired with are kept, without a handle. The result lists
(movable mask, holdable mask or None) pairs, ordered by movable detection and, within one part,
by decreasing overlap; handles that were not accepted are reported with the reason.
Masks are (H, W) bool in the pixels of the image the detector saw.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vitacman.perception.detections import HOLDABLE, MOVABLE, Detections


@dataclass(frozen=True)
class PartPair:
    """One movable part and its handle. Indices refer to the detections; overlap is
    |holdable & movable| / |holdable| (None without a handle)."""

    movable_index: int
    movable_mask: np.ndarray
    holdable_index: int | None = None
    holdable_mask: np.ndarray | None = None
    overlap: float | None = None


@dataclass
class Pairing:
    """pairs: every movable part (one pair per accepted handle, or one without a handle);
    unpaired_holdables: (detection index, reason) for handles that were not accepted."""

    pairs: list[PartPair]
    unpaired_holdables: list[tuple[int, str]] = field(default_factory=list)


def overlap_ratios(holdable_masks: np.ndarray, movable_masks: np.ndarray) -> np.ndarray:
    """(A, B): |holdable_a & movable_b| / |holdable_a| (0 for an empty holdable mask), from
    (A, H, W) and (B, H, W) bool masks."""
    hold, mov = np.asarray(holdable_masks, bool), np.asarray(movable_masks, bool)
    hold = hold.reshape(len(hold), int(np.prod(hold.shape[1:])))
    mov = mov.reshape(len(mov), int(np.prod(mov.shape[1:])))
    inter = hold.astype(np.float32) @ mov.T.astype(np.float32)
    area = hold.sum(1, dtype=np.float64)[:, None]
    return np.where(area > 0, inter / np.maximum(area, 1.0), 0.0)


def pair_parts(detections: Detections, min_ratio: float = 0.8) -> Pairing:
    """Pair the holdable and movable detections of `detections` (masks required)."""
    if detections.masks is None:
        raise ValueError("pair_parts needs masks: run the mask stage on the detections first")
    if not 0.0 < min_ratio <= 1.0:
        raise ValueError(f"min_ratio must be in (0, 1], got {min_ratio}")
    masks = detections.masks
    movable = np.flatnonzero(detections.labels == MOVABLE)
    holdable = np.flatnonzero(detections.labels == HOLDABLE)
    ratios = overlap_ratios(masks[holdable], masks[movable])
    handles: dict[int, list[tuple[float, int]]] = {int(m): [] for m in movable}
    unpaired = []
    for row, h in enumerate(holdable):
        if not masks[h].any():
            unpaired.append((int(h), "empty holdable mask"))
            continue
        if movable.size == 0:
            unpaired.append((int(h), "no movable part detected"))
            continue
        best = int(ratios[row].argmax())
        ratio = float(ratios[row, best])
        if ratio < min_ratio:
            unpaired.append((int(h), f"largest overlap with a movable part is {ratio:.2f} of the "
                                     f"handle's area (< {min_ratio:g})"))
            continue
        handles[int(movable[best])].append((ratio, int(h)))
    pairs = []
    for m in movable:
        found = sorted(handles[int(m)], key=lambda rh: (-rh[0], rh[1]))
        if not found:
            pairs.append(PartPair(int(m), masks[m]))
        pairs += [PartPair(int(m), masks[m], h, masks[h], ratio) for ratio, h in found]
    return Pairing(pairs, unpaired)
