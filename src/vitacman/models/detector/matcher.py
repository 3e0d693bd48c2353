"""Hungarian matching of DETR predictions to ground-truth boxes (scipy's linear_sum_assignment).

Cost of prediction q for target t (Deformable-DETR's, with the focal classification cost):
    w_class * (focal(p_qc, 1) - focal(p_qc, 0)) + w_bbox * |b_q - b_t|_1 - w_giou * GIoU(b_q, b_t)
with p_qc = sigmoid(logit) of the target's class c and boxes in normalised cxcywh.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment

from vitacman.models.detector.box_ops import cxcywh_to_xyxy, generalized_box_iou


class HungarianMatcher:
    def __init__(self, cost_class: float = 2.0, cost_bbox: float = 5.0, cost_giou: float = 2.0,
                 focal_alpha: float = 0.25, focal_gamma: float = 2.0):
        self.cost_class, self.cost_bbox, self.cost_giou = cost_class, cost_bbox, cost_giou
        self.alpha, self.gamma = focal_alpha, focal_gamma

    @torch.no_grad()
    def cost_matrix(self, logits: torch.Tensor, boxes: torch.Tensor, labels: torch.Tensor,
                    target_boxes: torch.Tensor) -> torch.Tensor:
        """(Q, T) matching cost of one image: logits (Q, C), boxes (Q, 4) cxcywh, target
        labels (T,) class indices and boxes (T, 4) cxcywh."""
        prob = logits.float().sigmoid()[:, labels]
        neg = (1 - self.alpha) * prob ** self.gamma * -torch.log(1 - prob + 1e-8)
        pos = self.alpha * (1 - prob) ** self.gamma * -torch.log(prob + 1e-8)
        l1 = torch.cdist(boxes.float(), target_boxes.float(), p=1)
        giou = generalized_box_iou(cxcywh_to_xyxy(boxes.float()), cxcywh_to_xyxy(target_boxes))
        return self.cost_class * (pos - neg) + self.cost_bbox * l1 - self.cost_giou * giou

    @torch.no_grad()
    def __call__(self, logits: torch.Tensor, boxes: torch.Tensor,
                 targets: list[dict]) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Per image (prediction indices, target indices) of the minimum-cost assignment;
        logits (B, Q, C), boxes (B, Q, 4); targets[b] has `labels` (T,) and `boxes` (T, 4).
        A target listed several times (one-to-many matching) takes several predictions."""
        out = []
        for b, target in enumerate(targets):
            if len(target["labels"]) == 0:
                empty = torch.zeros(0, dtype=torch.int64)
                out.append((empty, empty))
                continue
            cost = self.cost_matrix(logits[b], boxes[b], target["labels"], target["boxes"])
            rows, cols = linear_sum_assignment(cost.cpu().numpy())
            out.append((torch.from_numpy(rows.astype(np.int64)),
                        torch.from_numpy(cols.astype(np.int64))))
        return out
