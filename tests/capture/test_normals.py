"""Capture normals where the depth was measured: the spread on a flat front with sensor-like
millimetre quantisation and noise, on the colour grid (before) and the depth grid (after)."""

import numpy as np
import pytest

from capture.synthetic_scenes import microwave_capture  # tests/ is on sys.path (its conftest)


@pytest.fixture(scope="module")
def noisy_capture(renderer, tmp_path_factory):
    """The shared microwave scene at a Femto Bolt's colour/depth pixel ratio (colour 960x540,
    ~2x finer than the 320x288 depth), depth with 1 mm Gaussian noise, then rounded to mm."""
    from dataclasses import replace

    from vitacman.capture import read_capture
    from vitacman.capture.synthetic import SyntheticCaptureSpec, write_synthetic_capture

    clean, _ = microwave_capture(tmp_path_factory, renderer,
                                 SyntheticCaptureSpec(color_width=960, color_height=540))
    d = clean.depth.astype(np.float64)
    noise = np.random.default_rng(0).normal(0.0, 0.001, d.shape)
    capture = replace(clean, depth=np.where(d > 0, np.round((d + noise) * 1000) / 1000, 0
                                            ).astype(np.float32))
    paths = write_synthetic_capture(capture, tmp_path_factory.mktemp("noisy"))
    return capture, read_capture(paths["color"], paths["depth"], paths["camera"])


def spread(frame, region):
    """(median angle to the region's mean normal in deg, the mean normal, pixels)."""
    m = region & frame.normals_valid
    n = frame.normals[m].astype(np.float64)
    mean = n.mean(0) / np.linalg.norm(n.mean(0))
    return float(np.median(np.degrees(np.arccos(np.clip(n @ mean, -1, 1))))), mean, int(m.sum())


def test_depth_grid_normals_are_less_noisy_and_agree_on_the_mean(noisy_capture):
    import cv2

    from vitacman.capture import process_capture
    from vitacman.geometry import unproject_depth

    capture, raw = noisy_capture
    truth = capture.ground_truth
    front = (truth.movable_ids == 1) & (truth.holdable_ids == 0)
    front = cv2.erode(front.astype(np.uint8), np.ones((15, 15), np.uint8)) > 0
    before, mean_before, n_before = spread(process_capture(raw, normal_grid="color"), front)
    after, mean_after, n_after = spread(process_capture(raw), front)
    print(f"flat-front median spread: colour grid {before:.2f} deg, depth grid {after:.2f} deg")
    assert before > 15.0 and after < 5.0  # measured 24.6 and 2.9
    assert n_after > 0.95 * n_before
    points, ok = unproject_depth(capture.reference_depth.astype(np.float64), capture.camera.color.K)
    centre = points[front & ok].mean(0)
    true_normal = truth.direction(1, centre)  # a door's motion at a point is its normal
    tilt = np.degrees(np.arccos(abs(true_normal @ mean_after) / np.linalg.norm(true_normal)))
    assert tilt < 4.5  # measured 3.1 (the colour grid's 5.9)
    with pytest.raises(ValueError, match="normal_grid"):
        process_capture(raw, normal_grid="both")
