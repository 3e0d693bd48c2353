"""Box geometry in plain torch (no torchvision): conversions, pairwise and matched IoU /
generalised IoU, greedy class-aware NMS.

Formats: ``xyxy`` = (x0, y0, x1, y1) and ``cxcywh`` = (centre x, centre y, width, height), in
any one unit (pixels, or image-normalised [0, 1] with x right and y down). Boxes are (..., 4).
"""

from __future__ import annotations

import torch


def cxcywh_to_xyxy(boxes: torch.Tensor) -> torch.Tensor:
    cx, cy, w, h = boxes.unbind(-1)
    return torch.stack([cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h], dim=-1)


def xyxy_to_cxcywh(boxes: torch.Tensor) -> torch.Tensor:
    x0, y0, x1, y1 = boxes.unbind(-1)
    return torch.stack([(x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0], dim=-1)


def box_area(boxes_xyxy: torch.Tensor) -> torch.Tensor:
    """(...,) areas; degenerate (inverted) boxes have area 0."""
    wh = (boxes_xyxy[..., 2:] - boxes_xyxy[..., :2]).clamp(min=0)
    return wh[..., 0] * wh[..., 1]


def _overlaps(a: torch.Tensor, b: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """IoU, union and generalised IoU of broadcastable xyxy boxes a (..., 4) and b (..., 4)."""
    lo, hi = torch.maximum(a[..., :2], b[..., :2]), torch.minimum(a[..., 2:], b[..., 2:])
    wh = (hi - lo).clamp(min=0)
    inter = wh[..., 0] * wh[..., 1]
    union = box_area(a) + box_area(b) - inter
    iou = inter / union.clamp(min=1e-12)
    lo, hi = torch.minimum(a[..., :2], b[..., :2]), torch.maximum(a[..., 2:], b[..., 2:])
    wh = (hi - lo).clamp(min=0)
    enclosing = (wh[..., 0] * wh[..., 1]).clamp(min=1e-12)
    return iou, union, iou - (enclosing - union) / enclosing


def box_iou(a: torch.Tensor, b: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Pairwise IoU (N, M) and union (N, M) of xyxy boxes a (N, 4) and b (M, 4)."""
    iou, union, _ = _overlaps(a[:, None], b[None])
    return iou, union


def generalized_box_iou(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Pairwise generalised IoU (N, M) of xyxy boxes: IoU - (C - U) / C, C the area of the
    smallest box enclosing both (Rezatofighi et al. 2019); in [-1, 1]."""
    return _overlaps(a[:, None], b[None])[2]


def matched_box_iou(a: torch.Tensor, b: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """IoU (N,) and generalised IoU (N,) of the matched pairs of xyxy boxes a[i], b[i]
    (N, 4) each: the diagonals of `box_iou` and `generalized_box_iou` without the N x N work."""
    iou, _, giou = _overlaps(a, b)
    return iou, giou


def batched_nms(boxes_xyxy: torch.Tensor, scores: torch.Tensor, labels: torch.Tensor,
                iou_threshold: float) -> torch.Tensor:
    """Greedy NMS within each label: indices of kept boxes, highest score first.

    Greedy NMS keeps box i iff no kept box of the same label with a higher score overlaps it by
    more than `iou_threshold`; that recursion is solved as a fixed point over the (K, K)
    suppression matrix (at most K sweeps, usually a few), all boxes at once.
    """
    order = torch.argsort(scores, descending=True)
    boxes, labels = boxes_xyxy[order], labels[order]
    k = len(order)
    if k == 0:
        return order
    iou, _ = box_iou(boxes, boxes)
    earlier = torch.ones(k, k, dtype=torch.bool, device=boxes.device).triu(1)   # j < i: [j, i]
    suppresses = (iou > iou_threshold) & (labels[:, None] == labels[None, :]) & earlier
    keep = torch.ones(k, dtype=torch.bool, device=boxes.device)
    for _ in range(k):
        new = ~(suppresses & keep[:, None]).any(0)
        if torch.equal(new, keep):
            break
        keep = new
    return order[keep]
