"""Hungarian matching against brute force over every assignment; the cost against its formula."""

import itertools

import numpy as np
import torch

from vitacman.models.detector.matcher import HungarianMatcher


def test_matching_is_the_brute_force_minimum(rng):
    matcher = HungarianMatcher()
    for n_queries, n_targets in [(4, 1), (5, 3), (6, 6), (7, 4)]:
        logits = torch.from_numpy(rng.normal(0, 2, (1, n_queries, 2))).float()
        boxes = torch.from_numpy(rng.uniform(0.2, 0.6, (1, n_queries, 4))).float()
        target = {"labels": torch.from_numpy(rng.integers(0, 2, n_targets)),
                  "boxes": torch.from_numpy(rng.uniform(0.2, 0.6, (n_targets, 4))).float()}
        (rows, cols), = matcher(logits, boxes, [target])
        cost = matcher.cost_matrix(logits[0], boxes[0], target["labels"], target["boxes"]).numpy()
        best = min(sum(cost[q, t] for t, q in enumerate(perm))
                   for perm in itertools.permutations(range(n_queries), n_targets))
        assert len(rows) == n_targets and sorted(cols.tolist()) == list(range(n_targets))
        np.testing.assert_allclose(cost[rows, cols].sum(), best, rtol=1e-6, atol=1e-5)


def test_cost_entry_follows_its_formula():
    matcher = HungarianMatcher(cost_class=2.0, cost_bbox=5.0, cost_giou=2.0)
    logits = torch.tensor([[0.3, -1.2]])
    pred = torch.tensor([[0.5, 0.5, 0.2, 0.2]])          # xyxy (0.4, 0.4, 0.6, 0.6)
    target = torch.tensor([[0.55, 0.5, 0.2, 0.2]])       # xyxy (0.45, 0.4, 0.65, 0.6)
    p = 1 / (1 + np.exp(1.2))                            # class 1
    focal = 0.25 * (1 - p) ** 2 * -np.log(p) - 0.75 * p ** 2 * -np.log(1 - p)
    inter, union, enclosing = 0.15 * 0.2, 2 * 0.04 - 0.15 * 0.2, 0.25 * 0.2
    giou = inter / union - (enclosing - union) / enclosing
    expected = 2 * focal + 5 * 0.05 - 2 * giou
    got = matcher.cost_matrix(logits, pred, torch.tensor([1]), target)
    np.testing.assert_allclose(got.item(), expected, rtol=1e-5)


def test_one_to_many_matching_gives_each_target_k_queries(rng):
    matcher = HungarianMatcher()
    logits = torch.from_numpy(rng.normal(0, 2, (1, 6, 2))).float()
    boxes = torch.from_numpy(rng.uniform(0.2, 0.6, (1, 6, 4))).float()
    labels = torch.tensor([0, 1])
    target_boxes = torch.from_numpy(rng.uniform(0.3, 0.6, (2, 4))).float()
    repeated = {"labels": labels.repeat(3), "boxes": target_boxes.repeat(3, 1)}
    (rows, cols), = matcher(logits, boxes, [repeated])
    assert len(set(rows.tolist())) == 6                      # six distinct queries ...
    assert sorted((cols % 2).tolist()) == [0, 0, 0, 1, 1, 1]  # ... three per object
    cost = matcher.cost_matrix(logits[0], boxes[0], repeated["labels"], repeated["boxes"]).numpy()
    best = min(sum(cost[q, t] for t, q in enumerate(perm))
               for perm in itertools.permutations(range(6), 6))
    np.testing.assert_allclose(cost[rows, cols].sum(), best, rtol=1e-6, atol=1e-5)
