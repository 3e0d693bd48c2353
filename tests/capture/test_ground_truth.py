"""The ground truth written beside a synthetic capture: round trip and errors naming the file."""

import json

import numpy as np
import pytest

from vitacman.capture import CaptureError
from vitacman.capture.ground_truth import (
    CaptureGroundTruth,
    JointTruth,
    read_ground_truth,
    write_ground_truth,
)


@pytest.fixture
def truth():
    movable = np.zeros((6, 8), np.int16)
    movable[:, :4], movable[:, 4:] = 1, 2
    holdable = np.zeros_like(movable)
    holdable[2, 1:3] = 1
    joints = {1: JointTruth(1, "revolute", np.array([0.0, 1.0, 0.0]), np.array([0.2, 0, 1.0]), -1),
              2: JointTruth(2, "prismatic", np.array([0.0, 0.0, -1.0]), np.zeros(3), 1)}
    return CaptureGroundTruth(movable, holdable, joints)


def test_round_trip_and_queries(truth, tmp_path):
    path = write_ground_truth(truth, tmp_path, stem="a_")
    back = read_ground_truth(path)
    np.testing.assert_array_equal(back.movable_ids, truth.movable_ids)
    np.testing.assert_array_equal(back.holdable_ids, truth.holdable_ids)
    assert back.joints.keys() == {1, 2} and back.joints[1].open_sign == -1
    mask = np.zeros((6, 8), bool)
    mask[:, 3:6] = True  # 1 column of part 1, 2 of part 2
    assert back.part_under(mask) == 2
    # revolute about +y through (0.2, 0, 1), sign -1: a point at x = 0 moves along -(y x (-0.2,0,0))
    p = np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(back.direction(1, p), [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(back.flow(2, p[None], 0.05), [[0, 0, -0.05]], atol=1e-12)
    rot = back.flow(1, p[None], 0.1)[0]  # a chord of length 2 r sin(delta / 2)
    assert np.linalg.norm(rot) == pytest.approx(2 * 0.2 * np.sin(0.05))


def test_errors_name_the_file(truth, tmp_path):
    with pytest.raises(CaptureError, match=r"gt\.json: file not found"):
        read_ground_truth(tmp_path / "gt.json")
    path = write_ground_truth(truth, tmp_path)
    (tmp_path / "gt_holdable.png").unlink()
    with pytest.raises(CaptureError, match=r"gt_holdable\.png: file not found \(named by "
                                           r".*ground_truth\.json\)"):
        read_ground_truth(path)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"movable_ids": "gt_movable.png"}))
    with pytest.raises(CaptureError, match=r"bad\.json: not a ground-truth file \(KeyError"):
        read_ground_truth(bad)
    bad.write_text("{not json")
    with pytest.raises(CaptureError, match=r"bad\.json: not a ground-truth file"):
        read_ground_truth(bad)
