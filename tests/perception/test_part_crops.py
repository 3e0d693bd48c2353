"""Part crops: square windows around parts, the crop's pixels where `to_crop` puts them, and
`from_crop` undoing `to_crop`."""

import numpy as np
import pytest

from vitacman.perception.part_crops import crop_image, crop_windows, from_crop, to_crop


def test_window_is_the_square_around_the_part_with_the_margin():
    boxes = np.array([[10.0, 20.0, 50.0, 100.0], [0.0, 0.0, 30.0, 10.0]])
    windows = crop_windows(boxes, margin=0.25)
    np.testing.assert_allclose(windows, [[-30, 0, 90, 120], [-7.5, -17.5, 37.5, 27.5]])


def test_jitter_stays_in_its_bounds_and_is_reproducible():
    boxes = np.tile([[100.0, 100.0, 140.0, 200.0]], (500, 1))
    a = crop_windows(boxes, 0.1, shift=0.1, scale=0.2, rng=np.random.default_rng(4))
    b = crop_windows(boxes, 0.1, shift=0.1, scale=0.2, rng=np.random.default_rng(4))
    np.testing.assert_array_equal(a, b)
    side = a[:, 2] - a[:, 0]
    np.testing.assert_allclose(side, a[:, 3] - a[:, 1])
    assert np.all(side >= 120 * np.exp(-0.2) - 1e-9) and np.all(side <= 120 * np.exp(0.2) + 1e-9)
    assert side.std() > 5                       # the jitter happened
    shift = ((a[:, :2] + a[:, 2:]) / 2 - [120, 150]) / side[:, None]
    assert np.all(np.abs(shift) <= 0.1 + 1e-9) and np.abs(shift).max() > 0.05


def test_from_crop_undoes_to_crop():
    window = np.array([-12.0, 30.0, 88.0, 130.0])
    boxes = np.array([[0.0, 40.0, 10.0, 60.0], [50.0, 50.0, 80.0, 125.0]])
    np.testing.assert_allclose(from_crop(to_crop(boxes, window, 160), window, 160), boxes,
                               atol=1e-9)
    np.testing.assert_allclose(to_crop(boxes, window, 100), boxes - [-12, 30, -12, 30])


@pytest.mark.parametrize("size", [40, 200])          # shrinking (area averaged) and enlarging
def test_crop_pixels_are_where_to_crop_puts_them(size):
    rgb = np.full((300, 400, 3), 100, np.uint8)
    rgb[120:180, 200:230] = (250, 20, 20)            # a red bar, xyxy (200, 120, 230, 180)
    window = crop_windows(np.array([[190.0, 110.0, 250.0, 190.0]]), margin=0.5)[0]
    crop = crop_image(rgb, window, size)
    assert crop.shape == (size, size, 3) and crop.dtype == np.uint8
    x0, y0, x1, y1 = to_crop(np.array([[200.0, 120.0, 230.0, 180.0]]), window, size)[0]
    red = (crop[..., 0] > 175) & (crop[..., 1] < 60)
    ys, xs = np.nonzero(red)
    pixel = (window[2] - window[0]) / size           # image pixels per crop pixel
    tol = 1.5 + 1.0 / pixel
    assert abs(xs.min() - x0) < tol and abs(xs.max() + 1 - x1) < tol
    assert abs(ys.min() - y0) < tol and abs(ys.max() + 1 - y1) < tol
    # the window reaches past no edge here; one that does is black outside the image
    outside = crop_image(rgb, np.array([-100.0, -100.0, 100.0, 100.0]), size)
    assert outside[: size // 4, : size // 4].max() == 0
    assert (outside[-size // 4:, -size // 4:] == 100).all()


def edge_crossing(profile: np.ndarray, level: float) -> float:
    """Continuous position (pixel i spans [i, i + 1)) where a rising profile crosses level."""
    i = int(np.argmax(profile >= level))
    return i - 0.5 + (level - profile[i - 1]) / (profile[i] - profile[i - 1])


@pytest.mark.parametrize("size", [60, 250])            # 0.6x and 5x the window's pixels
def test_crop_edges_are_where_to_crop_puts_them_to_a_fraction_of_a_pixel(size):
    rgb = np.zeros((120, 160, 3), np.uint8)
    rgb[:, 80:] = 200                                   # a vertical step edge at x = 80
    rgb[70:, :, 1] = 200                                # a horizontal one at y = 70
    window = np.array([60.0, 40.0, 110.0, 90.0])        # 50 px a side
    crop = crop_image(rgb, window, size).astype(float)
    x = edge_crossing(crop[size // 8, :, 0], 100.0)
    y = edge_crossing(crop[:, size // 8, 1], 100.0)
    ex, ey = to_crop(np.array([[80.0, 70.0, 80.0, 70.0]]), window, size)[0, :2]
    assert abs(x - ex) < 0.1 and abs(y - ey) < 0.1
