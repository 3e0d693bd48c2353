"""Benchmark: the held-out direction stage of `table_direction_cpu` on a fixed small dataset.

Renders a small held-out set (a door, a table and a dishwasher, 4 views each, raster 320x240)
and scores it as the recipe's direction stage does: three flow nets of the recipe's layout
(narrow PointNet++, 1024 points a cloud, 8 deals of the points; random weights with a nonzero
head, since the time does not depend on what they learned) for Ours (k = 128), w/o normal
(k = 64) and FlowBot3D, Normal-only and the oracle (k = 16), each view cut to 4096 points.
Measured in the same run: the stage as it was before the shared work (every pass its own point
operations, every estimator its own neighbour search) and as it is now; prints both, the ratio,
where the time goes, and checks that both give the same errors.

    python benchmarks/bench_direction_stage.py
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import torch

from _common import make_index
from vitacman.data.builder import build_config, run_build
from vitacman.direction import (
    FlowBot3DEstimator,
    NormalOnlyEstimator,
    OracleEstimator,
    VitacmanEstimator,
)
from vitacman.eval import direction as ev
from vitacman.eval.methods import Method, ground_truth_flow, no_flow
from vitacman.models import flow_predictor
from vitacman.models.flow_predictor import network_flow

NETS = {"flownet": ("vitacman", ["mask", "normals"]), "flownet_no_normal": ("vitacman", ["mask"]),
        "flowbot3d": ("flowbot3d", ["mask"])}


def recipe_nets(root: Path) -> dict[str, Path]:
    """The three nets of table_direction_cpu's layout, saved with their 1024-point density."""
    from omegaconf import OmegaConf

    from vitacman.config import compose
    from vitacman.models.nets import build_net

    layout = OmegaConf.to_container(compose("train", ["experiment=flownet_smoke"]).model.net,
                                    resolve=True)
    paths = {}
    for i, (name, (kind, features)) in enumerate(NETS.items()):
        config = {"name": name, "kind": kind, "net": {**layout, "in_features": features}}
        with torch.random.fork_rng():
            torch.manual_seed(i)
            net = build_net(config)
            torch.nn.init.normal_(net.mlp_out[-1].weight)
        paths[name] = root / f"{name}.pt"
        torch.save({"model": net.state_dict(), "name": name, "config": config,
                    "data": {"num_points": 1024}}, paths[name])
    return paths


def methods(nets: dict[str, Path]) -> list[Method]:
    def flow(name):
        return network_flow(nets[name], name, None, 0, passes=8)

    return [Method("flowbot3d", FlowBot3DEstimator(), flow("flowbot3d"), "network"),
            Method("normal_only", NormalOnlyEstimator(), no_flow),
            Method("no_normal", VitacmanEstimator(k=64), flow("flownet_no_normal"), "network"),
            Method("vitacman", VitacmanEstimator(k=128), flow("flownet"), "network"),
            Method("oracle", OracleEstimator(k=16), ground_truth_flow, "ground_truth")]


def unshared(net, points, order, clouds) -> list:
    """The point operations of every pass computed anew, as before they were shared."""
    return [net.geometry(clouds[i:i + flow_predictor.BATCH_CLOUDS])
            for i in range(0, len(clouds), flow_predictor.BATCH_CLOUDS)]


def timed_run(split, nets, shared: bool) -> tuple[float, list, dict]:
    saved = flow_predictor.shared_geometry, ev.SharedNeighbours.kwargs
    if not shared:
        flow_predictor.shared_geometry = unshared
        ev.SharedNeighbours.kwargs = lambda self, estimator: {}
    try:
        start = time.perf_counter()
        records, seconds = ev.run_methods(split, methods(nets), progress=False, max_points=4096)
        return time.perf_counter() - start, records, seconds
    finally:
        flow_predictor.shared_geometry, ev.SharedNeighbours.kwargs = saved


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        index = make_index(tmp / "assets", ["door", "table", "dishwasher"], 1)
        dataset, render = build_config(index, tmp / "ds", "dataset.n_shards=1",
                                       "dataset.views_per_object=4", "render.width=320",
                                       "render.height=240")
        run_build(dataset, render, seed=0, shard=None, progress=False)
        split = ev.open_split(tmp / "ds" / "manifest.json", "test")
        nets = recipe_nets(tmp)
        before, old, _ = timed_run(split, nets, shared=False)
        after, new, seconds = timed_run(split, nets, shared=True)
    same = [r["errors"] for r in old] == [r["errors"] for r in new]
    print(f"held-out direction stage, {len(new)} parts of {len(split)} views (<= 4096 points), "
          f"3 nets x 8 passes at 1024 points, {torch.get_num_threads()} threads")
    print(f"  before (nothing shared): {before:7.2f} s")
    print(f"  now (shared):            {after:7.2f} s   x{before / after:.2f} faster; "
          f"the same errors: {same}")
    flows = sum(s["flow"] for s in seconds.values())
    fits = sum(s["estimate"] for s in seconds.values())
    print(f"  now: flows {100 * flows / after:.0f} %, estimators {100 * fits / after:.0f} %, "
          f"views and protocol {100 * (after - flows - fits) / after:.0f} %; per method "
          + ", ".join(f"{m} {s['flow']:.1f} + {s['estimate']:.1f} s"
                      for m, s in seconds.items()))


if __name__ == "__main__":
    main()
