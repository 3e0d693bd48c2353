"""Box prompts: the file format, its errors, the mapping through the lens, LabelMe."""

import json

import cv2
import numpy as np
import pytest

from vitacman.perception.detections import HOLDABLE, MOVABLE
from vitacman.perception.prompts import (
    PromptDetector,
    PromptError,
    labelme_to_prompts,
    main,
    read_prompts,
    undistorted_boxes,
)

K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
DIST = np.array([0.08, -0.05, 0.001, -0.0005, 0.01, 0, 0, 0])


def write(tmp_path, entries, name="p.json"):
    path = tmp_path / name
    path.write_text(json.dumps(entries))
    return path


def test_reads_the_coco_results_format(tmp_path):
    path = write(tmp_path, [{"bbox": [10, 20, 30, 40], "category_id": 2, "score": 0.7},
                            {"bbox": [15.5, 30, 4, 2], "category_id": 1}])
    boxes, labels, scores = read_prompts(path, (480, 640))
    np.testing.assert_allclose(boxes, [[10, 20, 40, 60], [15.5, 30, 19.5, 32]])
    assert labels.tolist() == [MOVABLE, HOLDABLE] and scores.tolist() == pytest.approx([0.7, 1.0])
    det = PromptDetector(path, (480, 640)).predict(np.zeros((480, 640, 3), np.uint8))
    assert len(det) == 2 and det.masks is None
    with pytest.raises(ValueError, match="prompts for a 640x480 image"):
        PromptDetector(path, (480, 640)).predict(np.zeros((240, 320, 3), np.uint8))


@pytest.mark.parametrize("entries,message", [
    ([], "no boxes"),
    ({"bbox": [1, 2, 3, 4]}, "expected a JSON list"),
    ([{"bbox": [1, 2, 3, 4], "category_id": 5}], r"entry 0: category_id 5; use 1"),
    ([{"bbox": [1, 2, 3, 4], "category_id": True}], r"category_id True"),
    ([{"bbox": [630, 2, 30, 4], "category_id": 2}], r"entry 0: bbox .* outside the 640x480"),
    ([{"bbox": [1, 2, 0, 4], "category_id": 2}], "no area"),
    ([{"bbox": [1, 2, 3], "category_id": 2}], "4 finite numbers"),
    ([{"category_id": 2}], "needs 'bbox'"),
    ([{"bbox": [1, 2, 3, 4], "category_id": 2, "score": 2}], "score must be"),
    ([{"bbox": [1, 2, 3, 4], "category_id": 1}], "no movable part"),
])
def test_bad_files_name_the_file_and_entry(tmp_path, entries, message):
    with pytest.raises(PromptError, match=message):
        read_prompts(write(tmp_path, entries), (480, 640))


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(PromptError, match="not found"):
        read_prompts(tmp_path / "absent.json", (480, 640))
    (tmp_path / "broken.json").write_text("[{")
    with pytest.raises(PromptError, match="broken.json: not a JSON file"):
        read_prompts(tmp_path / "broken.json", (480, 640))


def test_boxes_follow_the_lens_into_the_undistorted_image():
    """Every raw pixel of a box, undistorted one by one, lies in the mapped box; the mapped box
    is no larger than that set's bounds plus a pixel."""
    box = np.array([[40.0, 30.0, 200.0, 150.0]], np.float32)
    assert np.array_equal(undistorted_boxes(box, K, np.zeros(8), (480, 640)), box)
    mapped = undistorted_boxes(box, K, DIST, (480, 640))[0]
    u, v = np.meshgrid(np.arange(40, 200) + 0.5, np.arange(30, 150) + 0.5)
    pixels = np.c_[u.ravel(), v.ravel()] - 0.5
    moved = cv2.undistortPoints(pixels[:, None], K, DIST, P=K)[:, 0] + 0.5
    assert (moved >= mapped[:2] - 1e-3).all() and (moved <= mapped[2:] + 1e-3).all()
    assert np.all(np.abs(mapped - [*moved.min(0), *moved.max(0)]) < 1.0)
    assert np.abs(mapped - box[0]).max() > 2.0  # the lens does move this corner box


def test_labelme_conversion(tmp_path, capsys):
    labelme = {"shapes": [
        {"label": "movable", "points": [[100, 50], [20, 10]], "shape_type": "rectangle"},
        {"label": "Holdable", "points": [[30, 20], [40, 25]], "shape_type": "rectangle"},
        {"label": "movable", "points": [[1, 1], [2, 2], [3, 1]], "shape_type": "polygon"}]}
    assert labelme_to_prompts(labelme) == [
        {"bbox": [20, 10, 80, 40], "category_id": MOVABLE, "score": 1.0},
        {"bbox": [30, 20, 10, 5], "category_id": HOLDABLE, "score": 1.0}]
    path = write(tmp_path, labelme, "capture.json")
    assert main([str(path)]) == 0
    converted = write(tmp_path, json.loads(capsys.readouterr().out), "boxes.json")
    assert read_prompts(converted, (480, 640))[1].tolist() == [MOVABLE, HOLDABLE]
    bad = write(tmp_path, {"shapes": [{"label": "door", "points": [[0, 0], [1, 1]]}]}, "bad.json")
    assert main([str(bad)]) == 1 and "label 'door'" in capsys.readouterr().err
