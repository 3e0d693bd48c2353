"""`vitacman-eval eval=rollout`: manipulation success from visual initialisation.

For every movable part of the split's objects (an assets index from `vitacman-assets`), at the
closed state: render one view (camera frame: OpenCV), take the grasp (`grasp: view` -> the
grasp stage on that view, `grasp: handle` -> the ground-truth handle grasp), initialise the
direction from every direction method (estimated in the camera frame at the grasp point,
rotated to the world frame) and from the true direction rotated by each `oracle_rotated_deg`
angle (about a seeded random axis perpendicular to it), and run every controller. A failed
view, grasp or direction is a failed rollout with its reason, never dropped.

Outputs: results.json (per method x controller: n, successes, rate, Wilson interval, failure
reasons; success against initial direction error per controller), per_rollout.csv, table.md,
success_vs_error.png, rollout.gif (the first tacman rollout, from a fixed camera).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vitacman.assets.index import read_index
from vitacman.control import Recorder, RolloutConfig, RolloutWorld, handle_grasp, run_rollout
from vitacman.data._atomic import write_bytes_atomic, write_json_atomic
from vitacman.eval.plots import success_rate_plot
from vitacman.eval.stats import wilson_interval
from vitacman.geometry import axis_angle_to_matrix, joint_direction
from vitacman.perception import grasp_for_part, load_gripper_config
from vitacman.sim import (
    CameraSampling,
    RenderSettings,
    ViewSettings,
    closed_state,
    configure_renderer,
    opening_step,
    render_view,
    sample_cameras,
)

COLUMNS = ["object_id", "category", "part", "joint_type", "method", "controller", "success",
           "reason", "initial_error_deg", "opening", "opening_fraction", "target", "steps",
           "sim_time", "wall_time", "max_shear_mm", "max_twist_deg", "max_force", "recoveries",
           "markers"]


def rotated(direction: np.ndarray, angle_deg: float, rng: np.random.Generator) -> np.ndarray:
    """`direction` (3,) rotated by angle_deg about a random unit axis perpendicular to it."""
    axis = np.cross(direction, rng.normal(size=3))
    axis /= np.linalg.norm(axis)
    return axis_angle_to_matrix(axis, np.deg2rad(angle_deg)) @ direction


def select_parts(index: Path, split: str, shard: int, num_shards: int,
                 max_parts: int | None) -> list[tuple[object, int]]:
    """(model, part id) of the split's objects, this shard's objects only (every num_shards-th
    object, sorted by id), at most max_parts."""
    if not Path(index).exists():
        raise FileNotFoundError(f"no assets index at {index}: run vitacman-assets (and set "
                                "eval.assets_index=.../index.json)")
    if not 0 <= shard < num_shards:
        raise ValueError(f"eval.shard={shard} must be in [0, eval.num_shards={num_shards})")
    models = sorted((e.model for e in read_index(index) if e.split == split),
                    key=lambda m: m.object_id)[shard::num_shards]
    items = [(m, p.part_id) for m in models for p in m.movable_parts]
    if not items:
        raise ValueError(f"{index} has no {split!r} objects with movable parts (shard {shard})")
    return items[:max_parts] if max_parts else items


def initial_directions(view: Mapping, part_id: int, grasp_cam: np.ndarray, methods: list,
                       truth_world: np.ndarray, angles: list[float], T_world_cam: np.ndarray,
                       rng: np.random.Generator) -> dict[str, tuple[np.ndarray | None, str]]:
    """method name -> (direction (3,) world frame, "") or (None, why not)."""
    out = {}
    movable = view["movable"] == part_id
    for method in methods:
        try:
            d, info = method.estimator.estimate(view["points"], view["normals"], movable,
                                                method.flow(view, part_id), grasp_cam)
            out[method.name] = ((T_world_cam[:3, :3] @ np.asarray(d, np.float64), "")
                                if info["valid"] else (None, f"direction: {info['reason']}"))
        except ValueError as err:
            out[method.name] = (None, f"direction: bad input: {err}")
    for angle in angles:
        out[f"oracle_rotated_{angle:g}"] = (rotated(truth_world, angle, rng), "")
    return out


def run_part(world: RolloutWorld, part_id: int, cfg: Mapping, methods: list, gripper_cfg,
             rcfg: RolloutConfig, rng: np.random.Generator,
             recorder: Recorder | None) -> list[dict]:
    """Every (direction source, controller) rollout of one part: records for per_rollout.csv."""
    model = world.model
    gripper, settings, home = gripper_cfg
    qpos = closed_state(model)
    world.physics.reset(qpos)
    part = model.part(part_id)
    sign, _ = opening_step(float(qpos[part_id - 1]), part.lower, part.upper, np.inf)
    joint = world.joint_world(part_id, sign)
    T_world_cam = sample_cameras(world.scene.bounds(), 1, rng, CameraSampling(**cfg["camera"]))[0]
    view, reason = render_view(world.scene, qpos, T_world_cam, rng,
                               ViewSettings(**cfg["view"]))
    T_world_hand, width = None, np.nan
    if view is None:
        reason = f"view: {reason}"
    elif cfg["grasp"] == "view":
        grasp = grasp_for_part(view, part_id, gripper, home, settings)
        reason = "" if grasp.valid else f"grasp: {grasp.reason}"
        if grasp.valid:
            T_world_hand, width = T_world_cam @ grasp.T_cam_gripper, grasp.width
    elif cfg["grasp"] == "handle":
        grasp = handle_grasp(world.scene, part_id, gripper)
        reason = f"grasp: {grasp.reason}" if grasp.reason else ""
        T_world_hand, width = grasp.T_world_hand, grasp.width
    else:
        raise ValueError(f"eval.grasp must be view or handle, got {cfg['grasp']!r}")

    names = [m.name for m in methods] + [f"oracle_rotated_{a:g}" for a in cfg["oracle_rotated_deg"]]
    directions = {n: (None, reason) for n in names}
    if not reason:
        g_world = T_world_hand[:3, 3]
        truth = joint_direction(part.joint_type, joint["axis"], joint["origin"], g_world, sign)
        T_cam_world = np.linalg.inv(T_world_cam)
        g_cam = T_cam_world[:3, :3] @ g_world + T_cam_world[:3, 3]
        directions = initial_directions(view, part_id, g_cam, methods, truth,
                                        list(cfg["oracle_rotated_deg"]), T_world_cam, rng)
    records = []
    for name, (direction, why) in directions.items():
        for controller in cfg["controllers"]:
            base = {"object_id": model.object_id, "category": model.category, "part": part_id,
                    "joint_type": part.joint_type, "method": name, "controller": controller}
            if direction is None:
                records.append({**base, "success": False, "reason": why})
                continue
            record_this = recorder is not None and controller == "tacman" and not recorder.frames
            result = run_rollout(world, part_id, T_world_hand, width, direction, controller,
                                 rcfg, gripper, recorder if record_this else None)
            r = result.as_dict()
            records.append({**base, **{k: r[k] for k in COLUMNS if k in r},
                            "max_shear_mm": r["max_shear"] * 1e3,
                            "max_twist_deg": float(np.degrees(r["max_twist"]))})
    return records


def summarise(records: list[dict], methods: list[str], controllers: list[str],
              bins_deg: list[float]) -> dict:
    """Per method x controller success counts, rates, Wilson intervals, failure reasons; and
    per controller the success rate in bins of the initial direction error."""
    table = {}
    for m in methods:
        for c in controllers:
            rows = [r for r in records if r["method"] == m and r["controller"] == c]
            k = sum(bool(r["success"]) for r in rows)
            low, high = wilson_interval(k, len(rows))
            reasons: dict[str, int] = {}
            for r in rows:
                if not r["success"]:
                    key = r["reason"].split(":")[0]
                    reasons[key] = reasons.get(key, 0) + 1
            fractions = [r["opening_fraction"] for r in rows if "opening_fraction" in r]
            table[f"{m}/{c}"] = {"method": m, "controller": c, "n": len(rows), "successes": k,
                                 "rate": k / len(rows) if rows else None, "wilson_low": low,
                                 "wilson_high": high, "failure_reasons": reasons,
                                 "mean_opening_fraction": float(np.mean(fractions))
                                 if fractions else None}
    edges = np.asarray(bins_deg, float)
    curves = {}
    for c in controllers:
        errors = np.array([r["initial_error_deg"] for r in records
                           if r["controller"] == c and "initial_error_deg" in r])
        ok = np.array([bool(r["success"]) for r in records
                       if r["controller"] == c and "initial_error_deg" in r])
        which = np.digitize(errors, edges[1:-1]) if len(errors) else np.zeros(0, int)
        n = np.array([(which == b).sum() for b in range(len(edges) - 1)])
        s = np.array([ok[which == b].sum() for b in range(len(edges) - 1)])
        ci = np.array([wilson_interval(int(a), int(b)) for a, b in zip(s, n, strict=True)])
        curves[c] = {"x": ((edges[:-1] + edges[1:]) / 2).tolist(), "n": n.tolist(),
                     "successes": s.tolist(),
                     "rate": [float(a / b) if b else None for a, b in zip(s, n, strict=True)],
                     "low": ci[:, 0].tolist(), "high": ci[:, 1].tolist()}
    return {"table": table, "success_vs_error": {"bins_deg": edges.tolist(), "curves": curves}}


def markdown_table(summary: dict, methods: list[str], controllers: list[str],
                   skipped: dict[str, str]) -> str:
    lines = ["### Rollout success rate (95% Wilson interval), successes / rollouts", "",
             "| direction | " + " | ".join(controllers) + " |",
             "|---|" + "---|" * len(controllers)]
    for m in methods:
        cells = []
        for c in controllers:
            s = summary["table"][f"{m}/{c}"]
            cells.append("–" if not s["n"] else f"{100 * s['rate']:.0f}% "
                         f"({100 * s['wilson_low']:.0f}–{100 * s['wilson_high']:.0f}) "
                         f"{s['successes']}/{s['n']}")
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    lines += ["", "Failures by reason:", ""]
    for key, s in summary["table"].items():
        if s["failure_reasons"]:
            lines.append(f"- {key}: " + ", ".join(f"{r} {n}" for r, n in
                                                 sorted(s["failure_reasons"].items())))
    for name, reason in skipped.items():
        lines.append(f"- `{name}` did not run: {reason}")
    return "\n".join(lines) + "\n"


def per_rollout_csv(records: list[dict]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=COLUMNS, extrasaction="ignore", restval="")
    writer.writeheader()
    for r in records:
        writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


def run_eval(cfg, out_dir: Path) -> str:
    """Run the rollouts of cfg.eval, write the outputs; returns the table and the paths."""
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    from vitacman.eval.methods import build_methods

    ev = OmegaConf.to_container(cfg.eval, resolve=True)
    methods, skipped = build_methods(ev["methods"])
    rcfg = RolloutConfig.from_mapping(ev["control"])
    unknown = set(ev["controllers"]) - set(rcfg.controllers)
    if unknown:
        raise ValueError(f"eval.controllers: {sorted(unknown)} have no eval.control.controllers "
                         "config")
    gripper_cfg = load_gripper_config(ev["gripper"])
    items = select_parts(Path(ev["assets_index"]), ev["split"], int(ev["shard"]),
                         int(ev["num_shards"]), ev.get("max_parts"))
    render = RenderSettings(**ev["render"])
    configure_renderer(render)
    recorder = Recorder(every=int(ev["gif"]["every"])) if ev["gif"]["enabled"] else None
    records, world = [], None
    for model, part_id in tqdm(items, desc="rollouts", unit="part",
                               disable=not ev["progress"]):
        if world is None or world.model.object_id != model.object_id:
            world = RolloutWorld(model, rcfg, render)
        rng = np.random.default_rng([int(cfg.seed), len(records), part_id])
        records += run_part(world, part_id, ev, methods, gripper_cfg, rcfg, rng, recorder)

    names = [m.name for m in methods] + [f"oracle_rotated_{a:g}" for a in ev["oracle_rotated_deg"]]
    controllers = list(ev["controllers"])
    summary = summarise(records, names, controllers, list(ev["error_bins_deg"]))
    out_dir.mkdir(parents=True, exist_ok=True)
    results = {**summary, "parts": len(items), "rollouts": len(records),
               "skipped_methods": skipped, "grasp": ev["grasp"], "split": ev["split"],
               "shard": int(ev["shard"]), "num_shards": int(ev["num_shards"]),
               "wall_time": float(sum(r.get("wall_time", 0.0) for r in records)),
               "sim_time": float(sum(r.get("sim_time", 0.0) for r in records))}
    paths = [write_json_atomic(out_dir / "results.json", results),
             write_bytes_atomic(out_dir / "per_rollout.csv", per_rollout_csv(records).encode()),
             write_bytes_atomic(out_dir / "table.md",
                                markdown_table(summary, names, controllers, skipped).encode()),
             success_rate_plot({c: {k: np.asarray(v, float) for k, v in curve.items()}
                                for c, curve in summary["success_vs_error"]["curves"].items()},
                               out_dir / "success_vs_error.png",
                               title="rollout success vs initial direction error")]
    if recorder is not None and recorder.frames:
        paths.append(recorder.save(out_dir / "rollout.gif", fps=float(ev["gif"]["fps"])))
    for logger in (instantiate(c) for c in (cfg.get("logger") or {}).values()):
        logger.log_metrics({f"rollout/{k}/rate": s["rate"] for k, s in summary["table"].items()
                            if s["rate"] is not None})
        logger.save()
    return ((out_dir / "table.md").read_text()
            + f"\nvitacman-eval: {len(items)} parts, {len(records)} rollouts; outputs in "
            + f"{out_dir}: " + ", ".join(Path(p).name for p in paths))
