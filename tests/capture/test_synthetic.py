"""A SAPIEN-rendered capture in the Orbbec format, read back, undistorted and registered:
its colour-frame depth matches SAPIEN's own colour-camera depth render."""

import numpy as np
import pytest

sim = pytest.importorskip("vitacman.sim")


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    try:
        sim.check_rendering()
    except sim.RenderingUnavailable as err:
        pytest.skip(str(err))
    from vitacman.assets.catalog import procedural_catalog
    from vitacman.assets.index import read_index
    from vitacman.capture.synthetic import render_synthetic_capture, write_synthetic_capture

    result = procedural_catalog(tmp_path_factory.mktemp("assets"), ["storage_furniture"])
    model = read_index(result.index_json)[0].model
    qpos = np.array([0.6 * p.upper + 0.4 * p.lower for p in model.movable_parts])
    probe = sim.ArticulatedScene(model, sim.RenderSettings(width=16, height=16))
    centre = probe.bounds().mean(0)
    T_world_color = sim.look_at(centre + np.array([-1.6, -0.5, 0.6]), centre)
    capture = render_synthetic_capture(model, qpos, T_world_color)
    out = tmp_path_factory.mktemp("capture")
    paths = write_synthetic_capture(capture, out)
    return capture, paths


def test_written_in_the_orbbec_format(synthetic):
    import cv2

    from vitacman.capture import read_orbbec_ini

    capture, paths = synthetic
    assert {p.name for p in paths.values()} == {"color.png", "depth.png", "camera.ini"}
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
    diff = np.abs(frame.rgb.astype(float) - capture.reference_rgb.astype(float)).mean(-1)
    inner = diff[20:-20, 20:-20]
    raw_diff = np.abs(raw.rgb.astype(float) - capture.reference_rgb.astype(float)).mean(-1)
    print(f"colour: mean abs diff undistorted {inner.mean():.2f}, "
          f"raw {raw_diff[20:-20, 20:-20].mean():.2f}")
    assert np.median(inner) < 1.0 and inner.mean() < raw_diff[20:-20, 20:-20].mean()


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
