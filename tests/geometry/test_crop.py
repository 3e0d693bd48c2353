"""The window around a part: every part point inside, far points out, margins in diagonals."""

import numpy as np
import pytest

from vitacman.geometry import part_window


def cloud():
    gen = np.random.default_rng(0)
    points = gen.uniform(-1.0, 1.0, (2000, 3))
    part = np.all(np.abs(points - [0.5, 0.0, 0.0]) < [0.1, 0.2, 0.05], axis=1)
    return points, part


def test_the_window_is_the_parts_box_grown_by_diagonals():
    points, part = cloud()
    low, high = points[part].min(0), points[part].max(0)
    diagonal = np.linalg.norm(high - low)
    tight = part_window(points, part, 0.0)
    assert tight[part].all()
    np.testing.assert_array_equal(tight, np.all((points >= low) & (points <= high), axis=1))
    wide = part_window(points, part, 0.5)
    inside = np.all((points >= low - 0.5 * diagonal) & (points <= high + 0.5 * diagonal), axis=1)
    np.testing.assert_array_equal(wide, inside)
    assert tight.sum() < wide.sum() < len(points)


def test_no_part_gives_the_whole_cloud_and_bad_margins_are_refused():
    points, part = cloud()
    assert part_window(points, np.zeros(len(points), bool), 0.25).all()
    assert part_window(points, part, None).all()
    with pytest.raises(ValueError, match=">= 0"):
        part_window(points, part, -0.1)
