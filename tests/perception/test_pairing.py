"""Holdable <-> movable pairing on hand-made masks."""

import numpy as np
import pytest

from vitacman.perception import Detections, overlap_ratios, pair_parts
from vitacman.perception.detections import HOLDABLE, MOVABLE
from vitacman.perception.masks import box_of_mask

H, W = 40, 60


def rect(y0, y1, x0, x1):
    m = np.zeros((H, W), bool)
    m[y0:y1, x0:x1] = True
    return m


def detections(masks, labels):
    masks = np.stack(masks)
    boxes = np.stack([box_of_mask(m) for m in masks])
    return Detections(boxes, np.array(labels, np.int64), np.linspace(0.9, 0.5, len(labels))
                      .astype(np.float32), (H, W), masks)


@pytest.fixture
def three_doors():
    """Doors A | B | C side by side; handle 1 inside A; handle 2 straddles A and B half and half;
    handle 3 lies 90% on B; C has no handle. Detections interleave the labels."""
    door_a, door_b, door_c = rect(0, 40, 0, 20), rect(0, 40, 20, 40), rect(0, 40, 40, 60)
    h1, h_split, h_b = rect(10, 15, 12, 18), rect(30, 33, 14, 26), rect(5, 7, 18, 38)
    return detections([h1, door_a, h_split, door_b, h_b, door_c],
                      [HOLDABLE, MOVABLE, HOLDABLE, MOVABLE, HOLDABLE, MOVABLE])


def test_overlap_ratios_match_brute_force(rng):
    hold = rng.random((4, H, W)) < 0.1
    hold[3] = False  # an empty handle: ratio 0, not NaN
    mov = rng.random((3, H, W)) < 0.5
    got = overlap_ratios(hold, mov)
    for a in range(4):
        for b in range(3):
            inter = sum(bool(hold[a, y, x] and mov[b, y, x]) for y in range(H) for x in range(W))
            area = int(hold[a].sum())
            assert got[a, b] == pytest.approx(inter / area if area else 0.0, abs=1e-6)


def test_handles_pair_with_the_door_they_lie_on(three_doors):
    pairing = pair_parts(three_doors)
    got = [(p.movable_index, p.holdable_index) for p in pairing.pairs]
    # A keeps handle 1; the straddling handle 2 (50/50) is refused; handle 3 (90% on B) goes to
    # B; C stays without a handle
    assert got == [(1, 0), (3, 4), (5, None)]
    assert [p.overlap for p in pairing.pairs] == [pytest.approx(1.0), pytest.approx(0.9), None]
    assert pairing.pairs[2].holdable_mask is None
    np.testing.assert_array_equal(pairing.pairs[1].holdable_mask, three_doors.masks[4])
    np.testing.assert_array_equal(pairing.pairs[1].movable_mask, three_doors.masks[3])
    ((index, reason),) = pairing.unpaired_holdables
    assert index == 2 and "0.50" in reason


def test_threshold_is_a_fraction_of_the_handle_area(three_doors):
    assert [p.holdable_index for p in pair_parts(three_doors, 0.9).pairs] == [0, 4, None]
    strict = pair_parts(three_doors, 0.95)  # handle 3 covers only 0.9 of itself with B
    assert [(p.movable_index, p.holdable_index) for p in strict.pairs] == \
        [(1, 0), (3, None), (5, None)]
    assert sorted(i for i, _ in strict.unpaired_holdables) == [2, 4]
    # a low threshold accepts the straddling handle with the door it overlaps most
    masks = three_doors.masks.copy()
    masks[2] = rect(30, 33, 14, 27)  # 6 pixels on A, 7 on B
    loose = pair_parts(three_doors.with_masks(masks), 0.5)
    assert (3, 2) in [(p.movable_index, p.holdable_index) for p in loose.pairs]


def test_two_handles_on_one_door_give_two_pairs_best_first():
    door = rect(0, 40, 0, 30)
    small, large = rect(2, 4, 2, 6), rect(20, 25, 20, 35)  # large: 10 of 15 columns on the door
    pairing = pair_parts(detections([door, large, small], [MOVABLE, HOLDABLE, HOLDABLE]), 0.6)
    assert [(p.holdable_index, round(p.overlap, 3)) for p in pairing.pairs] == \
        [(2, 1.0), (1, 0.667)]


def test_no_movable_empty_handle_and_missing_masks():
    h = rect(0, 5, 0, 5)
    lone = pair_parts(detections([h], [HOLDABLE]))
    assert lone.pairs == [] and lone.unpaired_holdables == [(0, "no movable part detected")]
    with_empty = detections([rect(0, 40, 0, 60), np.zeros((H, W), bool)], [MOVABLE, HOLDABLE])
    empty = pair_parts(with_empty)
    assert [p.holdable_index for p in empty.pairs] == [None]
    assert empty.unpaired_holdables == [(1, "empty holdable mask")]
    no_masks = Detections(np.zeros((1, 4), np.float32), np.array([MOVABLE]),
                          np.ones(1, np.float32), (H, W))
    with pytest.raises(ValueError, match="needs masks"):
        pair_parts(no_masks)
    with pytest.raises(ValueError, match="min_ratio"):
        pair_parts(with_empty, 0.0)
