"""Box ops against hand values and a brute-force greedy NMS."""

import numpy as np
import pytest
import torch

from vitacman.models.detector.box_ops import (
    batched_nms,
    box_iou,
    cxcywh_to_xyxy,
    generalized_box_iou,
    matched_box_iou,
    xyxy_to_cxcywh,
)


def test_giou_matches_the_hand_computed_value():
    a = torch.tensor([[0.0, 0.0, 2.0, 2.0]])
    b = torch.tensor([[1.0, 1.0, 3.0, 3.0], [4.0, 0.0, 5.0, 1.0], [0.0, 0.0, 2.0, 2.0]])
    # overlap: I = 1, U = 7, enclosing C = 9 -> 1/7 - 2/9 = -5/63
    # disjoint: I = 0, U = 5, C = 5 * 2 = 10 -> 0 - 5/10
    expected = torch.tensor([[-5 / 63, -0.5, 1.0]])
    torch.testing.assert_close(generalized_box_iou(a, b), expected)
    torch.testing.assert_close(box_iou(a, b)[0], torch.tensor([[1 / 7, 0.0, 1.0]]))


def test_matched_iou_is_the_diagonal_of_the_pairwise(rng):
    a = cxcywh_to_xyxy(torch.from_numpy(rng.uniform(0.1, 0.6, (30, 4))).float())
    b = cxcywh_to_xyxy(torch.from_numpy(rng.uniform(0.1, 0.6, (30, 4))).float())
    iou, giou = matched_box_iou(a, b)
    torch.testing.assert_close(iou, box_iou(a, b)[0].diagonal())
    torch.testing.assert_close(giou, generalized_box_iou(a, b).diagonal())


def test_box_format_round_trip(rng):
    boxes = torch.from_numpy(rng.uniform(0, 1, (20, 4))).float()
    torch.testing.assert_close(xyxy_to_cxcywh(cxcywh_to_xyxy(boxes)), boxes)


def greedy_nms_reference(boxes, scores, labels, threshold):
    """The textbook loop: take the best remaining box, drop same-label boxes overlapping it."""
    order = list(np.argsort(-scores, kind="stable"))
    keep = []
    while order:
        i = order.pop(0)
        keep.append(i)
        rest = []
        for j in order:
            x0, y0 = max(boxes[i, 0], boxes[j, 0]), max(boxes[i, 1], boxes[j, 1])
            x1, y1 = min(boxes[i, 2], boxes[j, 2]), min(boxes[i, 3], boxes[j, 3])
            inter = max(0.0, x1 - x0) * max(0.0, y1 - y0)
            area = lambda k: (boxes[k, 2] - boxes[k, 0]) * (boxes[k, 3] - boxes[k, 1])  # noqa: E731
            iou = inter / (area(i) + area(j) - inter)
            if not (labels[i] == labels[j] and iou > threshold):
                rest.append(j)
        order = rest
    return keep


@pytest.mark.parametrize("threshold", [0.3, 0.5, 0.7])
def test_nms_matches_the_greedy_loop(rng, threshold):
    for _ in range(5):
        xy = rng.uniform(0, 50, (40, 2))
        boxes = np.concatenate([xy, xy + rng.uniform(5, 30, (40, 2))], 1)
        scores = rng.permutation(40) / 40.0 + 0.01
        labels = rng.integers(1, 3, 40)
        kept = batched_nms(torch.from_numpy(boxes).float(), torch.from_numpy(scores).float(),
                           torch.from_numpy(labels), threshold)
        assert kept.tolist() == greedy_nms_reference(boxes, scores, labels, threshold)
