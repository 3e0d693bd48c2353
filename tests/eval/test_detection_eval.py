"""COCO metrics against known values (ground truth scores 1.0, a shifted box its IoU's share
of the thresholds) and the detection runner's outputs."""

import json

import cv2
import numpy as np
import pytest
from pycocotools.coco import COCO
from tests.models.detector.conftest import TINY_NET, write_synthetic_coco

from vitacman.config import compose
from vitacman.eval.detection import run_eval
from vitacman.models.detector.lightning import DetectorModule
from vitacman.models.detector.metrics import coco_map, object_category_map
from vitacman.models.lightning import export_weights


def load_gt(annotations: dict) -> COCO:
    gt = COCO()
    gt.dataset = annotations
    gt.createIndex()
    return gt


def test_ground_truth_predictions_score_one_for_boxes_and_masks(tmp_path):
    write_synthetic_coco(tmp_path, n_images=4, splits=("test",))
    gt = COCO(str(tmp_path / "coco" / "test" / "annotations.json"))
    results = [{"image_id": a["image_id"], "category_id": a["category_id"], "bbox": a["bbox"],
                "segmentation": a["segmentation"], "score": 0.9} for a in gt.dataset["annotations"]]
    for iou_type in ("bbox", "segm"):
        metrics = coco_map(gt, results, iou_type)
        for group in ("all", "holdable", "movable"):
            assert metrics[group]["mAP"] == pytest.approx(1.0)
            assert metrics[group]["AP50"] == pytest.approx(1.0)


def test_shifted_box_scores_the_share_of_thresholds_its_iou_passes():
    # GT 100 x 100; prediction shifted 10 px: IoU = 90 / 110 = 0.818 passes 0.50..0.80 (7 of 10)
    gt = load_gt({"images": [{"id": 1, "width": 300, "height": 300}],
                  "annotations": [{"id": 1, "image_id": 1, "category_id": 2, "area": 10000.0,
                                   "bbox": [50.0, 50.0, 100.0, 100.0], "iscrowd": 0}],
                  "categories": [{"id": 1, "name": "holdable"}, {"id": 2, "name": "movable"}]})
    result = [{"image_id": 1, "category_id": 2, "bbox": [60.0, 50.0, 100.0, 100.0],
               "score": 0.8}]
    metrics = coco_map(gt, result)
    assert metrics["movable"]["mAP"] == pytest.approx(0.7)
    assert metrics["movable"]["AP50"] == pytest.approx(1.0)
    assert metrics["movable"]["AP75"] == pytest.approx(1.0)
    assert metrics["movable"]["APl"] == pytest.approx(0.7)      # area 10000 > 96^2
    assert metrics["movable"]["APs"] is None and metrics["holdable"]["mAP"] is None
    assert metrics["all"]["mAP"] == pytest.approx(0.7)          # holdable has no GT: not averaged


def test_object_categories_are_scored_on_their_own_images():
    """A door view predicted exactly and an oven view shifted 10 px (IoU 0.818): the door
    scores 1.0 and the oven 0.7, each on its own image; an image without a category is left
    out."""
    box = [50.0, 50.0, 100.0, 100.0]
    images = [{"id": i, "width": 300, "height": 300, "category": c}
              for i, c in ((1, "door"), (2, "oven"))] + [{"id": 3, "width": 300, "height": 300}]
    gt = load_gt({"images": images,
                  "annotations": [{"id": i, "image_id": i, "category_id": 2, "area": 10000.0,
                                   "bbox": box, "iscrowd": 0} for i in (1, 2, 3)],
                  "categories": [{"id": 1, "name": "holdable"}, {"id": 2, "name": "movable"}]})
    results = [{"image_id": 1, "category_id": 2, "bbox": box, "score": 0.9},
               {"image_id": 2, "category_id": 2, "bbox": [60.0, 50.0, 100.0, 100.0],
                "score": 0.8}]
    by_category = object_category_map(gt, results)
    assert list(by_category) == ["door", "oven"]
    assert by_category["door"]["movable"]["mAP"] == pytest.approx(1.0)
    assert by_category["oven"]["movable"]["mAP"] == pytest.approx(0.7)
    assert by_category["oven"]["all"]["mAP"] == pytest.approx(0.7)
    assert by_category["door"]["holdable"]["mAP"] is None


def test_categories_cut_the_ground_truth_to_their_images(tmp_path):
    """eval.categories: the images of those object categories and their annotations only; a
    category without images is a clear error naming the split's."""
    from vitacman.eval.detection import images_of_categories

    images = [{"id": i, "width": 300, "height": 300, "category": c}
              for i, c in ((1, "door"), (2, "oven"), (3, "box"))]
    gt = load_gt({"images": images,
                  "annotations": [{"id": 10 + n, "image_id": i, "category_id": 2,
                                   "area": 100.0, "bbox": [0.0, 0.0, 10.0, 10.0], "iscrowd": 0}
                                  for n, i in enumerate((1, 2, 3, 3))],
                  "categories": [{"id": 1, "name": "holdable"}, {"id": 2, "name": "movable"}]})
    cut = images_of_categories(gt, ["door", "box"], tmp_path / "annotations.json")
    assert sorted(cut.getImgIds()) == [1, 3] and sorted(cut.getAnnIds()) == [10, 12, 13]
    assert object_category_map(cut, []).keys() == {"box", "door"}
    with pytest.raises(ValueError, match=r"\['table'\] have no image .* 'door', 'oven'\]"):
        images_of_categories(gt, ["table"], tmp_path / "annotations.json")


def test_runner_writes_the_table_json_csv_and_grid(tmp_path):
    root = write_synthetic_coco(tmp_path / "data", n_images=5, splits=("test",))
    module = DetectorModule(model={"name": "detector", "kind": "detector", "net": TINY_NET})
    weights = export_weights(module, tmp_path / "model.pt")
    cfg = compose("eval", ["eval=detection", f"eval.checkpoint={weights}",
                           f"eval.dataset={root}", "eval.progress=false", "eval.grid_images=5",
                           "eval.grid_score_threshold=0.0"])
    out = tmp_path / "out"
    summary = run_eval(cfg, out)
    results = json.loads((out / "results.json").read_text())
    assert results["images"] == 5 and results["segm"] is None
    assert set(results["bbox"]) == {"all", "holdable", "movable"}
    table = (out / "table.md").read_text()
    assert "| **mAP** | **AP50** | **AP75** | **APs** | **APm** | **APl** |" in table
    assert "boxes, holdable" in table and "Masks: not evaluated" in table and table in summary
    assert set(results["bbox_by_object_category"]) == {"storage_furniture"}
    assert results["bbox_by_object_category"]["storage_furniture"] == results["bbox"]
    assert "Boxes by object category" in table and "| storage_furniture, movable |" in table
    csv_lines = (out / "metrics.csv").read_text().splitlines()
    assert csv_lines[0] == "iou_type,class,mAP,AP50,AP75,APs,APm,APl"
    assert any(line.startswith("bbox,storage_furniture/movable,") for line in csv_lines)
    detections = json.loads((out / "detections.json").read_text())
    assert len(detections) == results["detections"] > 0
    grid = cv2.imread(str(out / "predictions.png"))
    assert grid.shape == (2 * 96, 4 * 128, 3)
    # boxes are drawn: the grid differs from the bare images tiled
    bare = cv2.imread(str(root / "coco" / "test" / "images" / "synth_0000__v000.png"))
    assert not np.array_equal(grid[:96, :128], bare)


def test_runner_needs_a_checkpoint(tmp_path):
    cfg = compose("eval", ["eval=detection", f"eval.dataset={tmp_path}"])
    with pytest.raises(ValueError, match="eval.checkpoint is not set"):
        run_eval(cfg, tmp_path)
