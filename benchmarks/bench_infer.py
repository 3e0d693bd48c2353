"""Benchmark: `vitacman-infer` end to end on a 1920x1080 capture in the Orbbec format.

A procedural microwave rendered by SAPIEN as a Femto Bolt sees it (colour 1920x1080, NFOV
depth 640x576), box prompts from its rendered part ids, region masks, and three direction
stages measured in the same run: Normal-only (the reference), a flow net of the
`table_direction_cpu` recipe's layout (narrow PointNet++, 1024 points a cloud, random weights
with a nonzero head: the time does not depend on what the weights learned) with 8 passes and
k = 128, and the same with k = 16. Prints each run's wall time (the command, as a user types it,
start-up included) and its per-stage table from `timings.json`, and the ratios to Normal-only.

    python benchmarks/bench_infer.py
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BIN = Path(sys.executable).parent


def render_capture(root: Path) -> tuple[dict, object]:
    """The microwave capture written under root: (paths, SyntheticCapture)."""
    from vitacman import sim
    from vitacman.assets.catalog import procedural_catalog
    from vitacman.assets.index import read_index
    from vitacman.capture.synthetic import (
        SyntheticCaptureSpec,
        render_synthetic_capture,
        write_synthetic_capture,
    )

    sim.check_rendering()
    model = read_index(procedural_catalog(root / "assets", ["microwave"]).index_json)[0].model
    (part,) = model.movable_parts
    qpos = np.array([part.lower + 0.15 * (part.upper - part.lower)])
    bounds = sim.ArticulatedScene(model, sim.RenderSettings(width=16, height=16)).bounds()
    centre, diag = bounds.mean(0), np.linalg.norm(bounds[1] - bounds[0])
    pose = sim.look_at(centre + diag * np.array([-1.15, -0.32, 0.32]), centre)
    spec = SyntheticCaptureSpec(color_width=1920, color_height=1080, depth_width=640,
                                depth_height=576)
    capture = render_synthetic_capture(model, qpos, pose, spec)
    return write_synthetic_capture(capture, root / "capture"), capture


def box_prompts(capture, path: Path) -> Path:
    """The boxes of the rendered door and handle, moved into the raw (distorted) image."""
    import cv2

    from vitacman.perception.detections import HOLDABLE, MOVABLE
    from vitacman.perception.masks import box_of_mask

    truth, cam = capture.ground_truth, capture.camera
    prompts = []
    for category, ids in ((MOVABLE, truth.movable_ids), (HOLDABLE, truth.holdable_ids)):
        x0, y0, x1, y1 = box_of_mask(ids == 1)
        corners = np.array([[x0, y0], [x1, y0], [x0, y1], [x1, y1]], np.float64) - 0.5
        rays = cv2.undistortPoints(corners[:, None], cam.color.K, None)[:, 0]
        raw = cv2.projectPoints(np.c_[rays, np.ones(4)], np.zeros(3), np.zeros(3),
                                cam.color.K, cam.color_distortion)[0][:, 0] + 0.5
        lo, hi = raw.min(0), raw.max(0)
        prompts.append({"bbox": [*lo.tolist(), *(hi - lo).tolist()],
                        "category_id": int(category), "score": 0.9})
    path.write_text(json.dumps(prompts))
    return path


def recipe_net(path: Path) -> Path:
    """A flow net of table_direction_cpu's layout recording its 1024-point density."""
    import torch
    from omegaconf import OmegaConf

    from vitacman.config import compose
    from vitacman.models.nets import build_net

    model = OmegaConf.to_container(compose("train", ["experiment=flownet_smoke"]).model,
                                   resolve=True)
    with torch.random.fork_rng():
        torch.manual_seed(0)
        net = build_net(model)
        torch.nn.init.normal_(net.mlp_out[-1].weight)
    torch.save({"model": net.state_dict(), "name": model["name"], "config": model,
                "data": {"num_points": 1024}}, path)
    return path


def run_infer(paths: dict, boxes: Path, out: Path, extra: list[str]) -> tuple[float, dict]:
    """(wall seconds of the command, its timings.json)."""
    start = time.perf_counter()
    done = subprocess.run(
        [str(BIN / "vitacman-infer"), f"capture.color={paths['color']}",
         f"capture.depth={paths['depth']}", f"capture.camera={paths['camera']}",
         "detector=prompts", f"detector.prompts={boxes}", "mask=region",
         f"paths.output_dir={out}", *extra], capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(done.stderr[-2000:])
    (run_dir,) = (out / "infer" / "runs").iterdir()
    return wall, json.loads((run_dir / "timings.json").read_text())


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        paths, capture = render_capture(root)
        boxes = box_prompts(capture, root / "boxes.json")
        net = recipe_net(root / "flownet.pt")
        flow = [f"direction.checkpoint={net}", "direction.passes=8"]
        runs = {"normal_only": [],  # no checkpoint: the Normal-only stage
                "flow net, 8 passes, k=128": [*flow, "direction.estimator.k=128"],
                "flow net, 8 passes, k=16": [*flow, "direction.estimator.k=16"]}
        results = {}
        for i, (name, extra) in enumerate(runs.items()):
            results[name] = run_infer(paths, boxes, root / f"run{i}", extra)
    ref_wall = results["normal_only"][0]
    print("vitacman-infer, 1920x1080 colour + 640x576 depth, box prompts, region masks")
    stages = list(next(iter(results.values()))[1]["seconds"])
    print("| run | wall s | x Normal-only | " + " | ".join(stages) + " |")
    print("|---|---:|---:|" + "---:|" * len(stages))
    for name, (wall, timings) in results.items():
        cells = " | ".join(f"{timings['seconds'].get(s, 0.0):.2f}" for s in stages)
        print(f"| {name} | {wall:.2f} | {wall / ref_wall:.2f} | {cells} |")
    print(f"target: the flow net with 8 passes in <= 5 s wall: "
          f"{results['flow net, 8 passes, k=128'][0]:.2f} s")


if __name__ == "__main__":
    main()
