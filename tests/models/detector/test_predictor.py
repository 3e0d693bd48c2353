"""Detector post-processing: with `hflip_tta` the detections are those of the image and of its
mirror image mapped back, pooled before NMS."""

import numpy as np
import torch
from tests.models.detector.conftest import TINY_NET

from vitacman.models.detector.net import build_detector
from vitacman.models.detector.predictor import Detector, merge_mirrored

KEEP_ALL = {"score_threshold": 0.0, "nms_iou": 1.0, "top_k": 1000, "max_detections": 1000}


def test_merge_mirrored_puts_each_mirror_after_its_image_with_cx_mirrored_back():
    logits = torch.arange(2 * 3 * 2, dtype=torch.float32).reshape(2, 3, 2)
    boxes = torch.tensor([[[0.2, 0.5, 0.1, 0.1]] * 3, [[0.3, 0.4, 0.2, 0.1]] * 3])
    merged_logits, merged_boxes = merge_mirrored(logits, boxes)
    assert merged_logits.shape == (1, 6, 2) and merged_boxes.shape == (1, 6, 4)
    assert torch.equal(merged_logits[0, 3:], logits[1])
    assert torch.allclose(merged_boxes[0, 3], torch.tensor([0.7, 0.4, 0.2, 0.1]))
    assert torch.equal(merged_boxes[0, :3], boxes[0])


def test_hflip_tta_pools_the_image_and_its_mirror_mapped_back():
    torch.manual_seed(0)
    net = build_detector(TINY_NET)
    width, height = TINY_NET["image_size"]
    rgb = np.random.default_rng(0).integers(0, 255, (height, width, 3), dtype=np.uint8)
    plain = Detector(net, KEEP_ALL)
    own = plain.predict(rgb)
    mirror = plain.predict(np.ascontiguousarray(rgb[:, ::-1]))
    mirror_boxes = mirror.boxes_xyxy.copy()
    mirror_boxes[:, [0, 2]] = width - mirror.boxes_xyxy[:, [2, 0]]
    pooled = Detector(net, {**KEEP_ALL, "hflip_tta": True}).predict(rgb)

    def rows(boxes, labels, scores):
        table = np.column_stack([boxes, labels, scores])
        return table[np.lexsort(table.T[::-1])]

    expected = rows(np.concatenate([own.boxes_xyxy, mirror_boxes]),
                    np.concatenate([own.labels, mirror.labels]),
                    np.concatenate([own.scores, mirror.scores]))
    assert len(pooled.scores) == len(expected) == 2 * 2 * TINY_NET["head"]["num_queries"]
    np.testing.assert_allclose(rows(pooled.boxes_xyxy, pooled.labels, pooled.scores), expected,
                               atol=1e-4)
    assert not np.allclose(np.sort(own.scores), np.sort(mirror.scores))   # the mirror differs
