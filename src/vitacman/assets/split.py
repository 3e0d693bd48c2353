"""Train / val / test assignment of objects, by category (the paper's) or by object.

`by: category`: the objects of `train` categories are split train/val at the object level
(`val_fraction` of each category, exactly rounded), those of `test` categories are test, and
those of the optional `val` categories are all val (a category no net trains on, validating
generalisation to a new category as the test split asks for it).
`by: object`: each category's objects are split by `fractions` {train, val, test}. Both are
seeded: the same seed and the same objects give the same split.
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping, Sequence

import numpy as np

SPLITS = ("train", "val", "test")


def _shuffled(ids: Sequence[str], seed: int, category: str) -> list[str]:
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), zlib.crc32(category.encode())]))
    ids = sorted(ids)
    return [ids[i] for i in rng.permutation(len(ids))]


def _counts(n: int, fractions: Sequence[float]) -> list[int]:
    """n items divided by `fractions` (summing to 1), largest remainder first."""
    raw = np.asarray(fractions, float) * n
    counts = np.floor(raw).astype(int)
    for i in np.argsort(-(raw - counts), kind="stable")[: n - counts.sum()]:
        counts[i] += 1
    return counts.tolist()


def assign_splits(objects: Mapping[str, str], split: Mapping, seed: int) -> dict[str, str]:
    """object id -> "train" | "val" | "test" for `objects` (object id -> category)."""
    by = split.get("by")
    if by == "category":
        fractions = None
        groups = {"train": set(split["train"]), "val": set(split.get("val") or ()),
                  "test": set(split["test"])}
        for a, b in (("train", "test"), ("train", "val"), ("val", "test")):
            if groups[a] & groups[b]:
                both = sorted(groups[a] & groups[b])
                raise ValueError(f"split {split.get('name')!r}: categories {both} in {a} and {b}")
        val = float(split.get("val_fraction", 0.0))
    elif by == "object":
        fractions = [float(split["fractions"].get(s, 0.0)) for s in SPLITS]
        if min(fractions) < 0 or abs(sum(fractions) - 1) > 1e-9:
            raise ValueError(
                f"split {split.get('name')!r}: fractions must be >= 0 and sum to 1, got {fractions}"
            )
    else:
        raise ValueError(f"split.by must be 'category' or 'object', got {by!r}")
    result = {}
    for category in sorted(set(objects.values())):
        if fractions is None and not any(category in g for g in groups.values()):
            name = split.get("name")
            raise ValueError(f"split {name!r}: {category!r} is in none of train, val and test")
        ids = _shuffled([i for i, c in objects.items() if c == category], seed, category)
        if fractions is not None:
            counts = _counts(len(ids), fractions)
        elif category in groups["test"]:
            counts = [0, 0, len(ids)]
        elif category in groups["val"]:
            counts = [0, len(ids), 0]
        else:
            counts = _counts(len(ids), [1 - val, val, 0.0])
        names = [s for s, c in zip(SPLITS, counts, strict=True) for _ in range(c)]
        result.update(zip(ids, names, strict=True))
    return result
