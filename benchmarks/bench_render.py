"""Benchmark: SAPIEN rendering and the dataset builder on this machine.

Prints seconds per 640x480 view for rasterisation and ray tracing (render only, and a full
labelled view sample with ground-truth flow), ray tracing as a ratio of rasterisation, and the
builder's views per second with 1 and 2 worker processes (the ratio is the parallel speed-up),
all measured in this run on procedural objects written to a temporary folder.
"""

from __future__ import annotations

import multiprocessing as mp
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import make_index
from vitacman.assets.index import read_index
from vitacman.data.builder import build_config


def time_views(index: Path, shader: str, spp: int, n: int) -> tuple[float, float]:
    """(render-only seconds, full view-sample seconds) per view, after a warm-up frame."""
    from vitacman import sim

    settings = sim.RenderSettings(shader=shader, spp=spp)
    sim.configure_renderer(settings)
    model = read_index(index)[0].model
    scene = sim.ArticulatedScene(model, settings)
    rng = np.random.default_rng(0)
    cameras = sim.sample_cameras(scene.bounds(), n + 1, rng, sim.CameraSampling())
    scene.render(cameras[0])  # start-up and shader compilation
    start = time.perf_counter()
    for T in cameras[1:]:
        scene.render(T)
    render_only = (time.perf_counter() - start) / n
    start = time.perf_counter()
    for T in cameras[1:]:
        qpos = sim.sample_joint_state(model, rng, sim.JointSampling())
        sim.render_view(scene, qpos, T, rng, sim.ViewSettings())
    return render_only, (time.perf_counter() - start) / n


def _shard_job(args) -> None:
    from vitacman.data.builder import run_build

    dataset, render, shard = args
    run_build(dataset, render, seed=0, shard=shard, progress=False)


def builder_views_per_second(index: Path, root: Path, workers: int, views: int) -> float:
    dataset, render = build_config(index, root, "dataset.n_shards=2",
                                   f"dataset.views_per_object={views}",
                                   "dataset.max_objects_per_split_category=null")
    start = time.perf_counter()  # fresh processes: each pays SAPIEN's start-up, as a job does
    with mp.get_context("spawn").Pool(workers) as pool:
        pool.map(_shard_job, [(dataset, render, s) for s in range(2)])
    seconds = time.perf_counter() - start
    from vitacman.data.builder import merge

    return merge(root, 2)["counts"]["total"] / seconds


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        index = make_index(tmp / "assets", ["storage_furniture", "microwave"], 2)
        raster, raster_full = time_views(index, "default", 1, 8)
        print("SAPIEN rendering, 640x480, storage furniture, 2 CPU cores (lavapipe without GPU)")
        print(f"  raster:          {raster:6.3f} s/view render, {raster_full:6.3f} s/view labelled"
              " sample (normals, ids, flow per part)")
        # ray tracing needs its own process: SAPIEN's shader choice is process-wide
        ctx = mp.get_context("spawn")
        with ctx.Pool(1) as pool:
            rt1, rt1_full = pool.apply(time_views, (index, "rt", 1, 3))
        with ctx.Pool(1) as pool:
            rt8, _ = pool.apply(time_views, (index, "rt", 8, 2))
        print(f"  ray tracing 1 spp: {rt1:6.3f} s/view render ({rt1 / raster:5.1f}x raster), "
              f"{rt1_full:6.3f} s/view labelled")
        print(f"  ray tracing 8 spp: {rt8:6.3f} s/view render ({rt8 / raster:5.1f}x raster)")
        one = builder_views_per_second(index, tmp / "ds1", 1, 12)
        two = builder_views_per_second(index, tmp / "ds2", 2, 12)
        print("vitacman-build, raster, 4 objects x 12 views, 2 shards (process start-up included)")
        print(f"  1 worker:  {one:6.2f} views/s")
        print(f"  2 workers: {two:6.2f} views/s  ({two / one:4.2f}x one worker)")


if __name__ == "__main__":
    main()
