"""The mask stage on a ray-cast image: a slanted door with a bar handle in front of a wall."""

import sys

import numpy as np
import pytest

from vitacman.capture import filter_depth_edges
from vitacman.perception import (
    Detections,
    GroundTruthMasker,
    RegionMasker,
    fill_holes,
    ground_truth_detections,
    make_masker,
)
from vitacman.perception.detections import HOLDABLE, MOVABLE
from vitacman.perception.masks import box_iou, box_of_mask

F, WIDTH, HEIGHT = 300.0, 320, 240


def iou(a, b):
    return (a & b).sum() / (a | b).sum()


def ray_cast(rects):
    """Nearest hit per pixel of planar rectangles (centre, unit axes e1 e2, half sizes, id)."""
    u, v = np.meshgrid(np.arange(WIDTH, dtype=float), np.arange(HEIGHT, dtype=float))
    rays = np.stack([(u - (WIDTH - 1) / 2) / F, (v - (HEIGHT - 1) / 2) / F, np.ones_like(u)], -1)
    depth = np.full((HEIGHT, WIDTH), np.inf)
    ids = np.zeros((HEIGHT, WIDTH), int)
    for centre, e1, e2, (a, b), k in rects:
        n = np.cross(e1, e2)
        t = (n @ centre) / (rays @ n)
        local = t[..., None] * rays - centre
        hit = (np.abs(local @ e1) <= a) & (np.abs(local @ e2) <= b) & (t > 0) & (t < depth)
        depth[hit], ids[hit] = t[hit], k
    return depth, ids  # t along a ray with z = 1 is the depth z


@pytest.fixture(scope="module")
def scene():
    """ids: 1 wall, 2 door (yawed 25 deg), 3 handle bar standing 4 cm off the door; depth with
    1 mm noise, its depth edges dropped (0) as `vitacman.capture` does."""
    yaw = np.deg2rad(25.0)
    e1 = np.array([np.cos(yaw), 0.0, np.sin(yaw)])
    e2 = np.array([0.0, 1.0, 0.0])
    front = -np.cross(e1, e2)  # towards the camera
    door_c = np.array([0.0, 0.0, 1.3])
    depth, ids = ray_cast([
        (np.array([0.0, 0.0, 2.4]), np.eye(3)[0], e2, (3.0, 3.0), 1),
        (door_c, e1, e2, (0.22, 0.3), 2),
        (door_c + 0.12 * e1 + 0.04 * front, e1, e2, (0.012, 0.09), 3),
    ])
    rng = np.random.default_rng(0)
    palette = np.array([[0, 0, 0], [150, 150, 155], [190, 150, 95], [70, 70, 80]], float)
    shade = 0.9 + 0.1 * np.linspace(0, 1, WIDTH)[None, :, None]  # a soft light gradient
    rgb = np.clip(palette[ids] * shade + rng.normal(0, 2.0, (HEIGHT, WIDTH, 3)), 0, 255)
    depth = filter_depth_edges(depth + rng.normal(0, 0.001, depth.shape), 0.03)  # as a capture
    return rgb.astype(np.uint8), depth, ids


def test_region_grows_inside_the_box_to_the_part(scene):
    rgb, depth, ids = scene
    door, handle = (ids == 2) | (ids == 3), ids == 3  # a movable mask includes its handle
    boxes = np.stack([box_of_mask(door), box_of_mask(handle)]) + np.array([-4, -4, 4, 4])
    det = Detections(boxes.astype(np.float32), np.array([MOVABLE, HOLDABLE]),
                     np.ones(2, np.float32), (HEIGHT, WIDTH))
    out = RegionMasker()(rgb, depth, det)
    assert out.masks.shape == (2, HEIGHT, WIDTH)
    door_iou, handle_iou = iou(out.masks[0], door), iou(out.masks[1], handle)
    print(f"region masks: door IoU {door_iou:.3f}, handle IoU {handle_iou:.3f}")
    assert door_iou > 0.97 and handle_iou > 0.9
    assert out.masks[0][handle].all()  # the handle's hole in the door region is filled
    # without hole filling the door region stops at the handle
    bare = RegionMasker(fill_holes=False)(rgb, depth, det)
    assert bare.masks[0][handle].mean() < 0.1
    # nothing outside its box
    x0, y0, x1, y1 = boxes[1].astype(int)
    assert not out.masks[1][:, :x0].any() and not out.masks[1][:y0].any()


def test_region_without_depth_in_the_box_is_empty(scene):
    rgb, depth, _ = scene
    blank = depth.copy()
    blank[50:100, 50:100] = 0
    det = Detections(np.array([[55, 55, 95, 95]], np.float32), np.array([MOVABLE]),
                     np.ones(1, np.float32), (HEIGHT, WIDTH))
    assert not RegionMasker()(rgb, blank, det).masks.any()
    with pytest.raises(ValueError, match="disagree"):
        RegionMasker()(rgb, depth[:-1], det)


def test_fill_holes_up_to_an_area():
    m = np.zeros((20, 20), bool)
    m[2:18, 2:18] = True
    m[4:6, 4:6] = False      # a 4-pixel hole
    m[8:14, 8:14] = False    # a 36-pixel hole
    assert fill_holes(m).sum() == 256
    part = fill_holes(m, max_hole_area=10)
    assert part[4:6, 4:6].all() and not part[8:14, 8:14].any()


def test_ground_truth_detections_and_masker(scene):
    _, depth, ids = scene
    movable = np.where((ids == 2) | (ids == 3), 1, 0).astype(np.int16)
    holdable = np.where(ids == 3, 1, 0).astype(np.int16)
    det = ground_truth_detections(movable, holdable)
    assert det.labels.tolist() == [MOVABLE, HOLDABLE]
    np.testing.assert_array_equal(det.masks[0], (ids == 2) | (ids == 3))
    ys, xs = np.nonzero(ids == 3)
    np.testing.assert_array_equal(det.boxes_xyxy[1], [xs.min(), ys.min(), xs.max() + 1,
                                                      ys.max() + 1])
    # a shifted box of either label takes the instance of its own label
    shifted = Detections(det.boxes_xyxy[::-1] + 3, det.labels[::-1], det.scores,
                         det.image_size)
    got = GroundTruthMasker(movable, holdable)(np.zeros((*depth.shape, 3), np.uint8), depth,
                                               shifted)
    np.testing.assert_array_equal(got.masks, det.masks[::-1])
    far = Detections(np.array([[0, 0, 5, 5]], np.float32), np.array([MOVABLE]),
                     np.ones(1, np.float32), det.image_size)
    assert not GroundTruthMasker(movable, holdable)(
        np.zeros((*depth.shape, 3), np.uint8), depth, far).masks.any()


def test_box_iou_closed_form():
    a = np.array([[0, 0, 10, 10]], float)
    b = np.array([[5, 0, 15, 10], [20, 20, 30, 30], [0, 0, 10, 10]], float)
    np.testing.assert_allclose(box_iou(a, b), [[50 / 150, 0.0, 1.0]])


def test_make_masker_picks_the_stage(tmp_path, monkeypatch):
    masker, why = make_masker({"name": "auto", "sam2": {"checkpoint": None}})
    assert isinstance(masker, RegionMasker) and "no SAM2 checkpoint" in why
    tuned = make_masker({"name": "region", "region": {"color_tolerance": 5.0}})[0]
    assert tuned.color_tolerance == 5.0
    with pytest.raises(ValueError, match=r"mask\.sam2\.checkpoint"):
        make_masker({"name": "sam2", "sam2": {"checkpoint": None}})
    with pytest.raises(FileNotFoundError, match="nothere.pt"):
        make_masker({"name": "sam2", "sam2": {"checkpoint": str(tmp_path / "nothere.pt")}})
    ckpt = tmp_path / "sam2.pt"
    ckpt.write_bytes(b"weights")
    monkeypatch.setitem(sys.modules, "transformers", None)  # the library does not import
    with pytest.warns(UserWarning, match="sam2 cannot run: transformers does not import"):
        masker, why = make_masker({"name": "auto", "sam2": {"checkpoint": str(ckpt)}})
    assert isinstance(masker, RegionMasker) and "transformers does not import" in why
    with pytest.raises(ValueError, match="transformers does not import.*make setup"):
        make_masker({"name": "sam2", "sam2": {"checkpoint": str(ckpt)}})
    with pytest.raises(ValueError, match="ground truth"):
        make_masker({"name": "ground_truth"})
    with pytest.raises(ValueError, match="unknown mask stage"):
        make_masker({"name": "magic"})
