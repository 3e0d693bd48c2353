"""Depth refinement: the RANSAC disparity fit and the refiner interface."""

import numpy as np
import pytest

from vitacman.capture import (
    NoRefiner,
    RelativeDepthRefiner,
    make_refiner,
    ransac_disparity_fit,
    refine_depth,
)


def test_ransac_recovers_scale_shift_with_30_percent_outliers():
    rng = np.random.default_rng(7)
    n = 50_000
    pred = rng.uniform(0.1, 1.0, n)
    scale, shift = 1.7, 0.25
    sensor = scale * pred + shift + rng.normal(0.0, 0.002, n)
    outlier = rng.random(n) < 0.3
    sensor[outlier] = rng.uniform(0.0, 3.0, outlier.sum())
    a, b, inliers = ransac_disparity_fit(pred, sensor, None, iterations=300, threshold=0.01,
                                         seed=0)
    assert abs(a - scale) / scale < 1e-3 and abs(b - shift) / shift < 1e-3
    assert abs(a * 0.5 + b - (scale * 0.5 + shift)) < 1e-3  # mid-range disparity to 1e-3
    # the mask marks the true inliers (an outlier falling inside the band counts as one)
    in_band = np.abs(sensor - (scale * pred + shift)) < 0.01
    assert inliers[~outlier].mean() > 0.99
    assert (inliers & outlier).sum() <= (in_band & outlier).sum() + 50
    assert inliers.shape == pred.shape
    # deterministic in the seed
    again = ransac_disparity_fit(pred, sensor, None, iterations=300, threshold=0.01, seed=0)
    assert again[0] == a and again[1] == b and (again[2] == inliers).all()


def test_ransac_respects_mask_and_shape():
    rng = np.random.default_rng(1)
    pred = rng.uniform(0.2, 1.0, (40, 50))
    sensor = 2.0 * pred - 0.1
    mask = np.ones_like(pred, bool)
    mask[:, :10] = False
    sensor[:, :10] = 9.0  # garbage outside the mask
    a, b, inliers = ransac_disparity_fit(pred, sensor, mask, iterations=50, threshold=1e-3)
    assert a == pytest.approx(2.0, rel=1e-9) and b == pytest.approx(-0.1, abs=1e-9)
    assert inliers.shape == (40, 50) and not inliers[:, :10].any() and inliers[:, 10:].all()
    with pytest.raises(ValueError, match="at least 2"):
        ransac_disparity_fit(pred, sensor, np.zeros_like(mask))


def test_refine_depth_inverts_and_invalidates_non_positive():
    rng = np.random.default_rng(2)
    true_depth = rng.uniform(0.5, 2.5, (60, 80))
    relative = (1.0 / true_depth - 0.05) / 3.0  # disparity up to scale 3 and shift 0.05
    sensor = true_depth.copy()
    holes = rng.random(sensor.shape) < 0.2
    sensor[holes] = 0.0  # the refined depth fills the sensor's holes
    noisy = rng.random(sensor.shape) < 0.2
    sensor[noisy & ~holes] *= rng.uniform(1.3, 2.0, (noisy & ~holes).sum())  # multipath etc.
    relative[0, 0] = -1.0  # disparity <= 0 after the fit -> invalid
    out = refine_depth(sensor, relative, iterations=200, threshold=0.005)
    assert out.scale == pytest.approx(3.0, rel=1e-6) and out.shift == pytest.approx(0.05, rel=1e-5)
    assert out.depth[0, 0] == 0.0 and out.depth.dtype == np.float32
    np.testing.assert_allclose(out.depth[1:], true_depth[1:], rtol=1e-5)


def test_refiner_interface_none_and_stand_in_model():
    rng = np.random.default_rng(3)
    rgb = rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)
    depth = rng.uniform(0.5, 2.0, (30, 40)).astype(np.float32)
    none = make_refiner("none")
    assert isinstance(none, NoRefiner)
    out = none(rgb, depth)
    np.testing.assert_array_equal(out.depth, depth)
    assert out.depth is not depth and out.scale is None

    def stand_in(image):  # a relative model: disparity up to an affine map
        assert image.shape == (30, 40, 3)
        return 0.5 * (1.0 / depth) + 2.0

    refined = RelativeDepthRefiner(stand_in, iterations=100, threshold=1e-3)(rgb, depth)
    assert refined.scale == pytest.approx(2.0, rel=1e-5)
    assert refined.shift == pytest.approx(-4.0, rel=1e-5)
    np.testing.assert_allclose(refined.depth, depth, rtol=1e-5)
    with pytest.raises(ValueError, match="expected"):
        RelativeDepthRefiner(lambda im: np.ones((3, 3)))(rgb, depth)
    with pytest.raises(ValueError, match="unknown depth refiner"):
        make_refiner("magic")


def test_depth_anything_needs_its_file_and_transformers_before_any_work(tmp_path, monkeypatch):
    """Both are checked when the refiner is made, before a capture is processed (the file's
    layout too: tests/capture/test_depth_anything.py)."""
    import sys

    with pytest.raises(FileNotFoundError, match=r"da2.pth: Depth Anything V2 checkpoint not"):
        make_refiner("depth_anything_v2", checkpoint=tmp_path / "da2.pth")
    (tmp_path / "da2.pth").write_bytes(b"")
    monkeypatch.setitem(sys.modules, "transformers", None)  # the library does not import
    with pytest.raises(ValueError, match=r"needs the `transformers` library"):
        make_refiner("depth_anything_v2", checkpoint=tmp_path / "da2.pth")
    with pytest.raises(ValueError, match="checkpoint"):
        make_refiner("depth_anything_v2")
