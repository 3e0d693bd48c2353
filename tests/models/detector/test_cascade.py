"""The two-stage detector: handles found in the part crops come back to the image's pixels
with their scores weighted by the part's, duplicates from overlapping crops merged, the part
detector's own handles dropped and its parts kept as they are; its checkpoints load and evaluate."""

import json
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import torch
from tests.models.detector.conftest import TINY_NET, synthetic_view, write_synthetic_coco

from vitacman.config import compose
from vitacman.eval.detection import run_eval
from vitacman.models.detector.cascade import CascadeDetector, crop_margin, load_cascade
from vitacman.models.detector.lightning import DetectorModule
from vitacman.models.lightning import export_weights
from vitacman.perception.detections import HOLDABLE, MOVABLE, Detections


class KnownParts:
    """The part stage: the doors of each view (each twice, the copy shifted 2 px and scoring
    0.5), and a spurious holdable box the cascade must drop."""

    settings: dict = {}

    def __init__(self, doors: list[np.ndarray]):
        self.doors = doors

    def predict_batch(self, images):
        out = []
        for rgb, doors in zip(images, self.doors, strict=True):
            boxes = np.concatenate([doors, doors + 2, [[0, 0, 5, 5]]]).astype(np.float32)
            n = len(doors)
            labels = np.array([MOVABLE] * 2 * n + [HOLDABLE])
            scores = np.array([0.8] * n + [0.5] * n + [0.9], np.float32)
            out.append(Detections(boxes, labels, scores, rgb.shape[:2]))
        return out


class DarkBars:
    """The handle stage: the box around each crop's largest near-black blob (the handle bar of
    the synthetic views; not the image edge's blend into the black outside), score 0.6, and a
    movable box the cascade must drop."""

    settings: dict = {}
    net = SimpleNamespace(image_size=(96, 96))

    def predict_batch(self, crops):
        out = []
        for crop in crops:
            outside = cv2.dilate((crop.max(-1) <= 5).astype(np.uint8), np.ones((5, 5)))
            dark = ((crop.max(-1) < 50) & (outside == 0)).astype(np.uint8)
            _, _, stats, _ = cv2.connectedComponentsWithStats(dark)
            x, y, w, h, _ = stats[1 + np.argmax(stats[1:, 4])]
            box = [[x, y, x + w, y + h], [0, 0, 90, 90]]
            out.append(Detections(np.array(box, np.float32), np.array([HOLDABLE, MOVABLE]),
                                  np.array([0.6, 0.7], np.float32), crop.shape[:2]))
        return out


def door_and_handle_boxes(view):
    doors, handles = [], []
    for k in np.unique(view["movable_image"][view["movable_image"] > 0]):
        for mask, out in ((view["movable_image"] == k, doors), (view["holdable_image"] == k,
                                                                 handles)):
            ys, xs = np.nonzero(mask)
            out.append([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])
    return np.array(doors, float), np.array(handles, float)


def test_handles_found_in_the_crops_land_on_the_image_handles():
    rng = np.random.default_rng(0)
    views = [synthetic_view(rng, i, "test") for i in range(3)]
    doors, handles = zip(*(door_and_handle_boxes(v) for v in views), strict=True)
    cascade = CascadeDetector(KnownParts(list(doors)), DarkBars(), margin=0.1,
                              settings={"part_score_power": 1.0, "nms_iou": 0.5})
    for view, found, door, handle in zip(views, cascade.predict_batch([v["rgb"] for v in views]),
                                         doors, handles, strict=True):
        assert found.image_size == view["rgb"].shape[:2]
        movable = found.select(found.labels == MOVABLE)
        assert len(movable) == 2 * len(door)     # the part detector's parts, as it found them
        np.testing.assert_allclose(np.sort(movable.boxes_xyxy[movable.scores == 0.8], 0),
                                   np.sort(door, 0))
        got = found.select(found.labels == HOLDABLE)
        assert len(got) == len(handle)         # one per door: the shifted copy's NMS'd away
        np.testing.assert_allclose(got.scores, 0.6 * 0.8, rtol=1e-6)
        order = np.argsort(got.boxes_xyxy[:, 0])
        np.testing.assert_allclose(got.boxes_xyxy[order], handle[np.argsort(handle[:, 0])],
                                   atol=1.5)


def test_parts_under_the_threshold_or_past_max_parts_are_not_searched():
    rng = np.random.default_rng(0)
    view = synthetic_view(rng, 1, "test")                # two doors
    doors, _ = door_and_handle_boxes(view)
    only_best = CascadeDetector(KnownParts([doors]), DarkBars(), 0.1,
                                {"max_parts": 1, "nms_iou": 0.99})
    assert (only_best.predict(view["rgb"]).labels == HOLDABLE).sum() == 1
    none = CascadeDetector(KnownParts([doors]), DarkBars(), 0.1, {"part_score_threshold": 0.9})
    assert (none.predict(view["rgb"]).labels == HOLDABLE).sum() == 0
    with pytest.raises(ValueError, match="unknown cascade settings"):
        CascadeDetector(KnownParts([doors]), DarkBars(), 0.1, {"max_part": 1})


def test_cascade_checkpoints_load_and_evaluate(tmp_path):
    """Two untrained nets, whose scores sit near their 0.01 prior: every detection is kept
    (score threshold 0), and the weights come from a seed of the test's own, not from the
    global state other tests leave."""
    root = write_synthetic_coco(tmp_path / "data", n_images=3, splits=("test",))
    handle_net = {**TINY_NET, "image_size": [64, 64], "part_crops": {"margin": 0.2}}
    with torch.random.fork_rng():
        torch.manual_seed(0)
        parts = export_weights(DetectorModule(model={"name": "detector", "kind": "detector",
                                                     "net": TINY_NET}), tmp_path / "parts.pt")
        handles = export_weights(DetectorModule(model={"name": "detector", "kind": "detector",
                                                       "net": handle_net}),
                                 tmp_path / "handles.pt")
    assert crop_margin(handles) == 0.2
    with pytest.raises(ValueError, match="not a handle detector"):
        load_cascade(parts, parts)
    cascade = load_cascade(parts, handles, postprocess={"score_threshold": 0.0})
    assert cascade.settings["margin"] == 0.2 and cascade.handles.net.image_size == (64, 64)
    cfg = compose("eval", ["eval=detection", f"eval.checkpoint={parts}",
                           f"eval.handle_checkpoint={handles}", f"eval.dataset={root}",
                           "eval.progress=false", "eval.grid_images=2",
                           "eval.score_threshold=0.0",  # untrained: scores near the 0.01 prior
                           "eval.cascade.part_score_threshold=0.0", "eval.hflip_tta=true"])
    run_eval(cfg, tmp_path / "out")
    results = json.loads((tmp_path / "out" / "results.json").read_text())
    assert results["handle_checkpoint"] == str(handles) and results["images"] == 3
    assert results["postprocess"]["parts"]["hflip_tta"]
    assert results["postprocess"]["handles"]["hflip_tta"]
    assert results["postprocess"]["margin"] == 0.2
    detections = json.loads((tmp_path / "out" / "detections.json").read_text())
    assert {d["category_id"] for d in detections} == {HOLDABLE, MOVABLE}
