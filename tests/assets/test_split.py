"""Splits: the paper's category split (+ object-level val) and a stratified random one."""

from __future__ import annotations

from collections import Counter

import pytest
from omegaconf import OmegaConf

from vitacman.assets import CATEGORIES
from vitacman.assets.split import assign_splits
from vitacman.config import compose


def split_config(name):
    return OmegaConf.to_container(compose("assets", [f"split={name}"]).split, resolve=True)


def objects(per_category):
    return {f"{c}_{i:04d}": c for c in CATEGORIES for i in range(per_category)}


def tally(assignment, objs):
    return Counter((objs[i], s) for i, s in assignment.items())


def test_paper_split_holds_out_four_categories():
    paper = split_config("paper")
    assert paper["train"] == ["microwave", "refrigerator", "storage_furniture", "trash_can"]
    assert paper["test"] == ["dishwasher", "door", "oven", "table"]
    objs = objects(10)
    counts = tally(assign_splits(objs, paper, seed=0), objs)
    for c in paper["train"]:
        assert (counts[(c, "train")], counts[(c, "val")], counts[(c, "test")]) == (8, 2, 0)
    for c in paper["test"]:
        assert (counts[(c, "train")], counts[(c, "val")], counts[(c, "test")]) == (0, 0, 10)


def test_a_val_category_trains_no_net():
    split = split_config("paper_val_microwave")
    assert split["test"] == split_config("paper")["test"]
    objs = objects(10)
    counts = tally(assign_splits(objs, split, seed=0), objs)
    assert (counts[("microwave", "train")], counts[("microwave", "val")]) == (0, 10)
    for c in split["train"]:
        assert (counts[(c, "train")], counts[(c, "val")], counts[(c, "test")]) == (8, 2, 0)
    for c in split["test"]:
        assert counts[(c, "test")] == 10


def test_splits_are_seeded_and_independent_of_order():
    paper, objs = split_config("paper"), objects(10)
    a = assign_splits(objs, paper, seed=0)
    assert a == assign_splits(dict(reversed(list(objs.items()))), paper, seed=0)
    others = [assign_splits(objs, paper, seed=s) for s in range(1, 6)]
    assert any(o != a for o in others)


def test_random_split_is_stratified():
    random, objs = split_config("random"), objects(25)
    counts = tally(assign_splits(objs, random, seed=4), objs)
    for c in CATEGORIES:
        assert (counts[(c, "train")], counts[(c, "val")], counts[(c, "test")]) == (16, 4, 5)


def test_bad_splits():
    with pytest.raises(ValueError, match="'chair' is in none of train, val and test"):
        assign_splits({"x": "chair"}, split_config("paper"), 0)
    with pytest.raises(ValueError, match=r"\['door'\] in train and test"):
        assign_splits({}, {"by": "category", "train": ["door"], "test": ["door"]}, 0)
    with pytest.raises(ValueError, match=r"\['oven'\] in val and test"):
        assign_splits({}, {"by": "category", "train": [], "val": ["oven"], "test": ["oven"]}, 0)
    with pytest.raises(ValueError, match=r"\['door'\] in train and val"):
        assign_splits({}, {"by": "category", "train": ["door"], "val": ["door"], "test": []}, 0)
    with pytest.raises(ValueError, match="sum to 1"):
        assign_splits({}, {"by": "object", "fractions": {"train": 0.5, "test": 0.2}}, 0)
    with pytest.raises(ValueError, match="split.by"):
        assign_splits({}, {"by": "scene"}, 0)
