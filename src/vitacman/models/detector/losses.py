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
own terms, added with weight `weight_proposals` and reported as `proposal` (their weighted
class + bbox + giou sum). `proposal_assignment: hungarian` matches them one-to-one like a
decoder layer; `dense` (a convergence aid after Co-DETR's collaborative one-to-many heads and
FCOS's centre sampling) makes every token whose cell centre lies in a target's central region
(the box scaled by `dense_centre`, at least the token's cell) learn that target, the smallest
target where regions overlap, normalised by the number of such tokens: many positives per
object and step instead of one.

`class_loss: varifocal` (VarifocalNet, as RT-DETR uses it) replaces the decoder layers' focal
0/1 targets by the IoU of the matched box (detached), so scores rank boxes by how well they fit;
`proposal_class_loss` chooses the same for the proposals (focal by default: the top proposals
become the queries, and IoU targets would keep a tiny handle's low-IoU tokens out of them).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from vitacman.models.detector.box_ops import cxcywh_to_xyxy, matched_box_iou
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


def varifocal_loss(logits: torch.Tensor, onehot: torch.Tensor, quality: torch.Tensor,
                   alpha: float = 0.75, gamma: float = 2.0) -> torch.Tensor:
    """Summed varifocal loss: BCE of logits against the IoU-aware targets onehot * quality
    (same shape), positives weighted by their target, negatives by alpha * p ** gamma."""
    target = onehot * quality
    weight = alpha * logits.detach().sigmoid() ** gamma * (1 - onehot) + target
    return F.binary_cross_entropy_with_logits(logits, target, weight=weight, reduction="sum")


def dense_assignment(cells: torch.Tensor, boxes: torch.Tensor,
                     centre: float = 0.5) -> torch.Tensor:
    """(N,) index of the target each grid token learns, -1 for none: cells (N, 4) cxcywh of
    the tokens' cells, boxes (T, 4) cxcywh targets. A token learns a target when its cell
    centre is within max(centre * box, cell) / 2 of the box centre on both axes (so the cell
    holding a tiny box's centre always does); the smallest such target."""
    if len(boxes) == 0:
        return torch.full((len(cells),), -1, dtype=torch.int64, device=cells.device)
    offset = (cells[:, None, :2] - boxes[None, :, :2]).abs()                       # (N, T, 2)
    half = torch.maximum(boxes[None, :, 2:] * centre, cells[:, None, 2:]) / 2
    inside = (offset <= half).all(-1)
    area = torch.where(inside, (boxes[:, 2] * boxes[:, 3])[None], torch.inf)
    return torch.where(inside.any(1), area.argmin(1), -1)


class SetCriterion:
    def __init__(self, weight_class: float = 2.0, weight_bbox: float = 5.0,
                 weight_giou: float = 2.0, focal_alpha: float = 0.25, focal_gamma: float = 2.0,
                 aux: bool = True, matcher: dict | None = None, one_to_many_repeats: int = 1,
                 one_to_many_weight: float = 1.0, weight_proposals: float = 1.0,
                 proposal_assignment: str = "hungarian", dense_centre: float = 0.5,
                 class_loss: str = "focal", proposal_class_loss: str = "focal",
                 varifocal_alpha: float = 0.75):
        if proposal_assignment not in ("hungarian", "dense"):
            raise ValueError(f"loss.proposal_assignment {proposal_assignment!r}: "
                             "hungarian | dense")
        for key, value in (("class_loss", class_loss),
                           ("proposal_class_loss", proposal_class_loss)):
            if value not in ("focal", "varifocal"):
                raise ValueError(f"loss.{key} {value!r}: focal | varifocal")
        self.proposal_assignment, self.dense_centre = proposal_assignment, float(dense_centre)
        self.class_loss, self.proposal_class_loss = class_loss, proposal_class_loss
        self.varifocal_alpha = float(varifocal_alpha)
        self.weights = {"class": weight_class, "bbox": weight_bbox, "giou": weight_giou}
        self.repeats, self.repeat_weight = int(one_to_many_repeats), float(one_to_many_weight)
        self.alpha, self.gamma, self.aux = focal_alpha, focal_gamma, aux
        self.weight_proposals = float(weight_proposals)
        self.matcher = HungarianMatcher(focal_alpha=focal_alpha, focal_gamma=focal_gamma,
                                        **(matcher or {}))

    def layer_terms(self, logits: torch.Tensor, boxes: torch.Tensor, targets: list[dict],
                    num_boxes: float, class_loss: str | None = None) -> dict[str, torch.Tensor]:
        """class / bbox / giou terms of one decoder layer: logits (B, Q, C), boxes (B, Q, 4)."""
        return self.pair_terms(logits, boxes, targets, self.matcher(logits, boxes, targets),
                               num_boxes, class_loss or self.class_loss)

    def dense_terms(self, logits: torch.Tensor, boxes: torch.Tensor, cells: torch.Tensor,
                    targets: list[dict]) -> dict[str, torch.Tensor]:
        """class / bbox / giou terms of grid proposals, logits (B, N, C), boxes (B, N, 4),
        cells (N, 4), under the dense assignment, normalised by its number of positives."""
        indices = []
        for t in targets:
            assigned = dense_assignment(cells, t["boxes"], self.dense_centre)
            token = torch.nonzero(assigned >= 0).flatten()
            indices.append((token, assigned[token]))
        num_pos = max(float(sum(len(q) for q, _ in indices)), 1.0)
        return self.pair_terms(logits, boxes, targets, indices, num_pos,
                               self.proposal_class_loss)

    def pair_terms(self, logits: torch.Tensor, boxes: torch.Tensor, targets: list[dict],
                   indices: list[tuple[torch.Tensor, torch.Tensor]], norm: float,
                   class_loss: str) -> dict[str, torch.Tensor]:
        """class / bbox / giou terms of predictions paired with targets by `indices` (per
        image: prediction indices, target indices), each sum divided by `norm`; the class term
        `class_loss` (focal | varifocal)."""
        batch = torch.cat([torch.full_like(q, b) for b, (q, _) in enumerate(indices)])
        query = torch.cat([q for q, _ in indices])
        labels = torch.cat([t["labels"][j] for t, (_, j) in zip(targets, indices, strict=True)])
        matched = torch.cat([t["boxes"][j] for t, (_, j) in zip(targets, indices, strict=True)])
        onehot = torch.zeros_like(logits)
        onehot[batch, query, labels] = 1.0
        iou, giou = matched_box_iou(cxcywh_to_xyxy(boxes[batch, query]), cxcywh_to_xyxy(matched))
        if class_loss == "varifocal":
            quality = torch.zeros_like(logits)
            quality[batch, query, labels] = iou.detach()
            class_term = varifocal_loss(logits, onehot, quality, self.varifocal_alpha, self.gamma)
        else:
            class_term = sigmoid_focal_loss(logits, onehot, self.alpha, self.gamma)
        return {"class": class_term / norm,
                "bbox": F.l1_loss(boxes[batch, query], matched, reduction="sum") / norm,
                "giou": (1 - giou).sum() / norm}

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
        enc_logits, enc_boxes = outputs["enc_logits"].float(), outputs["enc_boxes"].float()
        if self.proposal_assignment == "dense":
            enc = self.dense_terms(enc_logits, enc_boxes, outputs["enc_cells"].float(), targets)
        else:
            enc = self.layer_terms(enc_logits, enc_boxes, targets, num_boxes,
                                   self.proposal_class_loss)
        proposal = sum(self.weights[k] * v for k, v in enc.items())
        return {"loss": total + self.weight_proposals * proposal, **last, "proposal": proposal}
