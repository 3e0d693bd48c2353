"""A SAPIEN-rendered capture in the Orbbec format, read back, undistorted and registered:
its colour-frame depth matches SAPIEN's own colour-camera depth render; its ground truth (part
ids, joint) agrees with the rendered geometry."""

import numpy as np
import pytest
from scipy import ndimage

from capture.synthetic_scenes import microwave_capture  # tests/ is on sys.path (its conftest)


@pytest.fixture(scope="module")
def synthetic(renderer, tmp_path_factory):
    return microwave_capture(tmp_path_factory, renderer)


def test_written_in_the_orbbec_format(synthetic):
    import cv2

    from vitacman.capture import read_orbbec_ini

    capture, paths = synthetic
    assert {p.name for p in paths.values()} == {"color.png", "depth.png", "camera.ini",
                                                "ground_truth.json"}
    depth = cv2.imread(str(paths["depth"]), cv2.IMREAD_UNCHANGED)
    assert depth.dtype == np.uint16 and depth.shape == (288, 320)
    assert 300 < np.median(depth[depth > 0]) < 5000  # millimetres
    text = paths["camera"].read_text()
    for section in ("[ColorIntrinsic]", "[ColorDistortion]", "[DepthIntrinsic]",
                    "[DepthDistortion]", "[D2CTransformParam]"):
        assert section in text
    cam = read_orbbec_ini(paths["camera"])
    np.testing.assert_allclose(cam.T_color_depth, capture.camera.T_color_depth, atol=1e-12)
    np.testing.assert_allclose(cam.depth_distortion, capture.camera.depth_distortion)
    assert (cam.color.width, cam.color.height) == (640, 360)
    # the PNG holds exactly the capture's depth, in millimetres
    assert np.abs(capture.depth - depth / 1000.0).max() < 1e-6


def test_registered_depth_matches_colour_camera_render(synthetic):
    from vitacman.capture import process_capture, read_capture

    capture, paths = synthetic
    raw = read_capture(paths["color"], paths["depth"], paths["camera"])
    frame = process_capture(raw, edge_threshold=0.03)
    ref = capture.reference_depth
    both = (frame.depth > 0) & (ref > 0)
    assert both.sum() > 0.5 * (ref > 0).sum()
    err = np.abs(frame.depth - ref)[both]
    assert np.median(err) < 2e-3
    assert (err < 5e-3).mean() > 0.95
    print(f"registered depth error: median {1000 * np.median(err):.2f} mm, within 5 mm "
          f"{(err < 5e-3).mean():.3f}, coverage {both.sum() / (ref > 0).sum():.3f}")
    # undistorted colour matches the colour camera's undistorted render
    # (on the object and around it: distortion leaves a flat background unchanged)
    diff = np.abs(frame.rgb.astype(float) - capture.reference_rgb.astype(float)).mean(-1)
    raw_diff = np.abs(raw.rgb.astype(float) - capture.reference_rgb.astype(float)).mean(-1)
    near = ndimage.binary_dilation(ref > 0, iterations=10)
    near[:20], near[-20:], near[:, :20], near[:, -20:] = False, False, False, False
    print(f"colour near the object: mean abs diff undistorted {diff[near].mean():.2f}, "
          f"raw {raw_diff[near].mean():.2f}")
    assert np.median(diff[near]) < 1.0 and diff[near].mean() < raw_diff[near].mean()


def test_normals_face_the_camera_and_match_the_reference(synthetic):
    from vitacman.capture import process_capture, read_capture
    from vitacman.geometry import normals_from_depth, unproject_depth

    capture, paths = synthetic
    frame = process_capture(read_capture(paths["color"], paths["depth"], paths["camera"]))
    points, _ = unproject_depth(frame.depth.astype(np.float64), frame.intrinsics.K)
    n, ok = frame.normals, frame.normals_valid
    assert ok.sum() > 10000
    assert ((n[ok] * points[ok]).sum(-1) < 0).all()
    ref_n, ref_ok = normals_from_depth(capture.reference_depth.astype(np.float64),
                                       frame.intrinsics.K)
    both = ok & ref_ok
    cos = np.clip((n[both] * ref_n[both]).sum(-1), -1, 1)
    assert np.median(np.degrees(np.arccos(cos))) < 10.0


def test_refiner_on_the_capture_recovers_scale_and_fills_holes(synthetic):
    from vitacman.capture import RelativeDepthRefiner, process_capture, read_capture

    capture, paths = synthetic
    ref = capture.reference_depth.astype(np.float64)
    seen = ref > 0

    def stand_in(rgb):  # a relative model that knows the scene: disparity up to 0.4 x + 0.2
        return np.where(seen, 0.4 / np.where(seen, ref, 1.0) + 0.2, -1.0)

    refiner = RelativeDepthRefiner(stand_in, iterations=200, seed=0)
    frame = process_capture(read_capture(paths["color"], paths["depth"], paths["camera"]),
                            refiner=refiner)
    r = frame.refinement
    assert r.scale == pytest.approx(2.5, rel=1e-2) and r.shift == pytest.approx(-0.5, abs=2e-2)
    both = (frame.depth > 0) & seen
    assert both.sum() >= 0.99 * seen.sum()  # the sensor's holes and edges are filled
    err = np.abs(frame.depth - ref)[both]
    assert np.median(err) < 2e-3 and (err < 5e-3).mean() > 0.95
    assert not (frame.depth[~seen] > 0).any()  # non-positive disparity -> invalid


def test_ground_truth_matches_the_rendered_door(synthetic):
    from vitacman.capture.ground_truth import read_ground_truth
    from vitacman.geometry import normals_from_depth, unproject_depth

    capture, paths = synthetic
    truth = read_ground_truth(paths["ground_truth"])  # as written
    np.testing.assert_array_equal(truth.movable_ids, capture.ground_truth.movable_ids)
    np.testing.assert_array_equal(truth.holdable_ids, capture.ground_truth.holdable_ids)
    ref = capture.reference_depth
    door, handle = truth.movable_ids == 1, truth.holdable_ids == 1
    assert door.sum() > 5000 and handle.sum() > 100 and (ref[door | handle] > 0).all()
    assert truth.part_under(door) == 1 and truth.part_under(~(door | handle)) == 0
    # the hinge axis lies in the door's plane, along the door's edge
    joint = truth.joints[1]
    assert joint.type == "revolute"
    K = capture.camera.color.K
    points, _ = unproject_depth(ref.astype(np.float64), K)
    normals, ok = normals_from_depth(ref.astype(np.float64), K)
    front = normals[door & ok]
    mean = front.mean(0) / np.linalg.norm(front.mean(0))
    assert abs(joint.axis @ mean) < 0.1
    lever = points[door] - joint.origin
    dist = np.linalg.norm(lever - (lever @ joint.axis)[:, None] * joint.axis, axis=1)
    assert dist.min() < 0.03 and dist.max() > 0.2
    # its ground-truth flow is the joint's rigid motion: lengths grow with the distance
    flow = truth.flow(1, points[door], 0.02)
    np.testing.assert_allclose(np.linalg.norm(flow, axis=1), 2 * dist * np.sin(0.01), rtol=1e-6)



def test_the_undistortion_border_takes_no_depth(synthetic):
    """Keeping the camera matrix leaves a black border in the undistorted colour image; no
    depth (so no point of scene.ply, no mask, no normal) is kept there. The capture's camera
    (its lens distortion) looking at a wall 1.5 m away that fills the depth camera's view."""
    from vitacman.capture import process_capture
    from vitacman.capture.images import RawCapture
    from vitacman.capture.registration import (
        color_coverage,
        register_depth,
        undistort_color,
        undistort_depth,
    )

    capture, _ = synthetic
    cam = capture.camera
    rgb = np.full((cam.color.height, cam.color.width, 3), 200, np.uint8)
    wall = np.full((cam.depth.height, cam.depth.width), 1.5, np.float32)
    raw = RawCapture(rgb, wall, cam, {"depth": "wall.png", "camera": "camera.ini"})
    covered = color_coverage(cam.color, cam.color_distortion)
    border = undistort_color(rgb, cam.color, cam.color_distortion)[~covered].max(-1)
    assert (~covered).sum() > 500 and (border == 0).mean() > 0.7  # a seam blends at its edge
    landed = register_depth(undistort_depth(wall, cam.depth, cam.depth_distortion),
                            cam.depth, cam.color, cam.T_color_depth)
    assert (landed[~covered] > 0).sum() > 1000  # the depth camera sees past the border
    frame = process_capture(raw)
    assert (frame.depth[~covered] == 0).all() and not frame.normals_valid[~covered].any()
    assert (frame.depth[covered] > 0).sum() > 0.95 * (landed[covered] > 0).sum()
