"""DETR set loss: Hungarian matching, then sigmoid focal classification + L1 + generalised IoU
box losses on the matched pairs, for the last decoder layer and (auxiliary) every earlier one.

Normalisation as in DETR: every term is summed over the batch and divided by the number of
target boxes (at least 1); the focal term over all queries and classes. Boxes are normalised
cxcywh; labels are class indices (COCO category id - 1).

One-to-many auxiliary matching (`one_to_many_repeats` k > 1, a convergence aid after H-DETR):
each layer's terms are added again, weighted by `one_to_many_weight`, with every target
listed k times, so up to k queries learn each object per step (inference keeps the last
layer and removes duplicates by NMS).

Encoder proposals (the head's `query_selection`: outputs "enc_logits", "enc_boxes") get their
own Hungarian-matched terms, added with weight `weight_proposals` and reported as `proposal`
(their weighted class + bbox + giou sum).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from vitacman.models.detector.box_ops import cxcywh_to_xyxy, generalized_box_iou
from vitacman.models.detector.matcher import HungarianMatcher


def sigmoid_focal_loss(logits: torch.Tensor, targets: torch.Tensor, alpha: float = 0.25,
                       gamma: float = 2.0) -> torch.Tensor:
    """Summed focal loss (Lin et al. 2017) of logits against 0/1 targets of the same shape."""
    prob = logits.sigmoid()
    ce = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")
    p_t = prob * targets + (1 - prob) * (1 - targets)
    loss = ce * (1 - p_t) ** gamma
    if alpha >= 0:
        loss = loss * (alpha * targets + (1 - alpha) * (1 - targets))
    return loss.sum()


class SetCriterion:
    def __init__(self, weight_class: float = 2.0, weight_bbox: float = 5.0,
                 weight_giou: float = 2.0, focal_alpha: float = 0.25, focal_gamma: float = 2.0,
                 aux: bool = True, matcher: dict | None = None, one_to_many_repeats: int = 1,
                 one_to_many_weight: float = 1.0, weight_proposals: float = 1.0):
        self.weights = {"class": weight_class, "bbox": weight_bbox, "giou": weight_giou}
        self.repeats, self.repeat_weight = int(one_to_many_repeats), float(one_to_many_weight)
        self.alpha, self.gamma, self.aux = focal_alpha, focal_gamma, aux
        self.weight_proposals = float(weight_proposals)
        self.matcher = HungarianMatcher(focal_alpha=focal_alpha, focal_gamma=focal_gamma,
                                        **(matcher or {}))

    def layer_terms(self, logits: torch.Tensor, boxes: torch.Tensor, targets: list[dict],
                    num_boxes: float) -> dict[str, torch.Tensor]:
        """class / bbox / giou terms of one decoder layer: logits (B, Q, C), boxes (B, Q, 4)."""
        indices = self.matcher(logits, boxes, targets)
        batch = torch.cat([torch.full_like(q, b) for b, (q, _) in enumerate(indices)])
        query = torch.cat([q for q, _ in indices])
        labels = torch.cat([t["labels"][j] for t, (_, j) in zip(targets, indices, strict=True)])
        matched = torch.cat([t["boxes"][j] for t, (_, j) in zip(targets, indices, strict=True)])
        onehot = torch.zeros_like(logits)
        onehot[batch, query, labels] = 1.0
        pred = boxes[batch, query]
        giou = generalized_box_iou(cxcywh_to_xyxy(pred), cxcywh_to_xyxy(matched)).diagonal()
        return {"class": sigmoid_focal_loss(logits, onehot, self.alpha, self.gamma) / num_boxes,
                "bbox": F.l1_loss(pred, matched, reduction="sum") / num_boxes,
                "giou": (1 - giou).sum() / num_boxes}

    def __call__(self, outputs: dict[str, torch.Tensor],
                 targets: list[dict]) -> dict[str, torch.Tensor]:
        """`loss` (weighted sum over layers and proposals), the last layer's unweighted terms
        and, with encoder proposals in `outputs`, their weighted sum `proposal`."""
        logits, boxes = outputs["logits"].float(), outputs["boxes"].float()
        num_boxes = max(float(sum(len(t["labels"]) for t in targets)), 1.0)
        layers = range(len(logits)) if self.aux else [len(logits) - 1]
        total = logits.new_zeros(())
        last = {}
        repeated = [{"labels": t["labels"].repeat(self.repeats),
                     "boxes": t["boxes"].repeat(self.repeats, 1)} for t in targets]
        for i in layers:
            terms = self.layer_terms(logits[i], boxes[i], targets, num_boxes)
            total = total + sum(self.weights[k] * v for k, v in terms.items())
            last = terms
            if self.repeats > 1:
                many = self.layer_terms(logits[i], boxes[i], repeated, num_boxes * self.repeats)
                total = total + self.repeat_weight * sum(self.weights[k] * v
                                                         for k, v in many.items())
        if "enc_logits" not in outputs:
            return {"loss": total, **last}
        enc = self.layer_terms(outputs["enc_logits"].float(), outputs["enc_boxes"].float(),
                               targets, num_boxes)
        proposal = sum(self.weights[k] * v for k, v in enc.items())
        return {"loss": total + self.weight_proposals * proposal, **last, "proposal": proposal}
