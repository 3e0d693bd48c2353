"""Benchmark: the direction benchmark runner, parts per second per method on this CPU.

Builds a small held-out set (a door and a table, 6 views each, raster 320x240) in a temporary
folder and times each learning-free method there; the reference is the oracle (the Vi-TacMan
estimator on ground-truth flow), so the ratios say how much cheaper each baseline is.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from _common import make_index
from vitacman.data.builder import build_config, run_build
from vitacman.direction import NormalOnlyEstimator, OracleEstimator, VitacmanEstimator
from vitacman.eval import direction as ev
from vitacman.eval.methods import Method, ground_truth_flow, no_flow


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        index = make_index(tmp / "assets", ["door", "table"], 1)
        dataset, render = build_config(index, tmp / "ds", "dataset.n_shards=1",
                                       "dataset.views_per_object=6", "render.width=320",
                                       "render.height=240")
        run_build(dataset, render, seed=0, shard=None, progress=False)
        split = ev.open_split(tmp / "ds" / "manifest.json", "test")
        methods = [Method("oracle", OracleEstimator(), ground_truth_flow),
                   Method("oracle_1024", VitacmanEstimator(max_samples=1024), ground_truth_flow),
                   Method("normal_only", NormalOnlyEstimator(), no_flow)]
        records, seconds = ev.run_methods(split, methods, progress=False)
        n = 2 * len(records)  # both grasp points
        print(f"direction runner, {len(records)} parts x 2 grasp points, views of <= 8192 points")
        for name, s in seconds.items():
            print(f"  {name:12s} {n / s:8.1f} estimates/s   ({seconds['oracle'] / s:5.1f}x oracle)")


if __name__ == "__main__":
    main()
