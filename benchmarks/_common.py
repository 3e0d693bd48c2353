"""Shared set-up of the benchmarks: procedural objects and small datasets in a temporary folder."""

from __future__ import annotations

import statistics
import time
from pathlib import Path

from vitacman.assets.catalog import procedural_catalog


def make_index(root: Path, categories: list[str], per_category: int) -> Path:
    """Procedural objects of the given categories and their asset index."""
    return Path(procedural_catalog(root, categories, per_category).index_json)


def timed(fn, repeats: int) -> float:
    """Median seconds of `repeats` calls of fn, after one warm-up call."""
    return timed_together({"fn": fn}, repeats)["fn"]


def timed_together(fns: dict, repeats: int) -> dict:
    """Median seconds per call of each fn, the fns called in turn within every repeat (after
    one warm-up call each), so that a shared machine's changing load falls on all alike."""
    for fn in fns.values():
        fn()
    times = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return {name: statistics.median(t) for name, t in times.items()}
