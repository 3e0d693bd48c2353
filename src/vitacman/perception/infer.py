"""`vitacman-infer`: the composed `infer` config -> the pipeline's result and its files.

Builds every stage from the config (`vitacman.perception.pipeline`), runs the pipeline on the
capture and writes the outputs (`vitacman.perception.outputs`); imports point one way, from
here down to those two.
"""

from __future__ import annotations

import time
from collections.abc import Collection, Mapping
from pathlib import Path

import numpy as np

from vitacman.data._atomic import write_json_atomic
from vitacman.perception.outputs import write_outputs
from vitacman.perception.pipeline import (
    InferenceResult,
    PipelineSettings,
    make_detector,
    make_direction_stage,
    run_pipeline,
)
from vitacman.perception.recipe import apply_recipe, read_recipe


def run_from_config(cfg, out_dir: str | Path, keep: Collection[str] = ()
                    ) -> tuple[InferenceResult, dict[str, Path]]:
    """vitacman-infer: the composed `infer` config -> result and written files. Every stage
    is built before the capture is processed, so a bad setting fails fast. With `recipe`
    (a finished table_direction_* seed folder) the direction method takes that run's nets
    and the settings chosen on val, except the `direction` keys in `keep` (given on the
    command line)."""
    from omegaconf import OmegaConf

    from vitacman.capture import CaptureError, frame_from_config
    from vitacman.capture.ground_truth import read_ground_truth
    from vitacman.config import CONF_DIR
    from vitacman.perception.grasp import load_gripper_config
    from vitacman.perception.masks import make_masker

    missing = [f"capture.{k}" for k in ("color", "depth", "camera")
               if OmegaConf.is_missing(cfg.capture, k)]
    if missing:
        raise ValueError(f"missing {', '.join(missing)}: pass capture.color=<colour image> "
                         "capture.depth=<16-bit depth PNG> capture.camera=<.ini or .json>")
    plain = {key: OmegaConf.to_container(cfg[key], resolve=True)
             for key in ("capture", "detector", "mask", "direction", "pipeline", "gripper")
             if cfg.get(key) is not None}
    applied = []
    if cfg.get("recipe"):
        recipe = read_recipe(cfg.recipe, plain["direction"].get("name", "vitacman"))
        plain["direction"], applied = apply_recipe(plain["direction"], recipe, keep)
    capture = plain["capture"]
    truth = read_ground_truth(capture["ground_truth"]) if capture.get("ground_truth") else None
    gripper_cfg = plain.get("gripper") or OmegaConf.to_container(
        OmegaConf.load(CONF_DIR / "gripper" / "default.yaml"))
    gripper, grasp_settings, home = load_gripper_config(gripper_cfg)
    settings = PipelineSettings(**plain.get("pipeline", {}))
    masker, mask_stage = make_masker(plain["mask"], truth)
    stage = make_direction_stage(plain["direction"], truth, settings.ground_truth_flow_delta)
    detector = make_detector(plain["detector"], truth, capture["camera"])

    start = time.perf_counter()
    frame = frame_from_config(capture)
    capture_seconds = time.perf_counter() - start
    if truth is not None and truth.movable_ids.shape != frame.depth.shape:
        raise CaptureError(f"{capture['ground_truth']}: part-id images are "
                           f"{truth.movable_ids.shape[1]}x{truth.movable_ids.shape[0]}, the "
                           f"colour image {frame.depth.shape[1]}x{frame.depth.shape[0]}")
    result = run_pipeline(frame, detector, masker, stage, gripper, home, grasp_settings,
                          settings)
    result.mask_stage, result.recipe = mask_stage, applied
    result.seconds = {"capture": capture_seconds - frame.refine_seconds,
                      "refine": frame.refine_seconds, **result.seconds}
    start = time.perf_counter()
    paths = write_outputs(result, out_dir, gripper, settings)
    result.seconds["outputs"] = time.perf_counter() - start
    paths["timings"] = write_json_atomic(Path(out_dir) / "timings.json", {
        "seconds": result.seconds, "total": sum(result.seconds.values()),
        "parts": len(result.parts)})
    return result, paths


def format_summary(result: InferenceResult, paths: Mapping[str, Path]) -> str:
    """A few printable lines: per pair the grasp and direction, or why not."""
    lines = [f"recipe: direction.{', direction.'.join(result.recipe)}"] if result.recipe else []
    lines += [f"{len(result.detections)} detections, {len(result.parts)} parts "
              f"(masks: {result.mask_stage}; direction: {result.direction_source})"]
    for i, part in enumerate(result.parts):
        g = (f"grasp width {1000 * part.grasp.width:.1f} mm" if part.grasp is not None
             else f"no grasp ({part.grasp_reason})")
        d = (f"direction {np.round(part.direction, 3).tolist()} at the {part.point_source}"
             if part.direction is not None else f"no direction ({part.direction_reason})")
        lines.append(f"  part {i}: {g}; {d}")
    for i, why in result.pairing.unpaired_holdables:
        lines.append(f"  handle {i} unpaired: {why}")
    total = sum(result.seconds.values())
    if total:
        lines += ["", "| stage | seconds | share |", "|---|---:|---:|"]
        lines += [f"| {name} | {s:.3f} | {100 * s / total:.0f} % |"
                  for name, s in result.seconds.items()]
        lines.append(f"| total | {total:.3f} | |")
    lines.append(f"outputs in {Path(paths['overlay']).parent}")
    return "\n".join(lines)
