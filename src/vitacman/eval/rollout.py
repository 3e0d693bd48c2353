"""`vitacman-eval eval=rollout`: manipulation success from visual initialisation.

Parts: the movable parts of the split's objects (an assets index from `vitacman-assets`; split
null: every object), the protocol's front classes first, each taken round robin over strata
(category x joint kind: prismatic, side hinge, flap) so that a `max_parts` cut samples every
category and joint kind evenly; shard i of n takes every n-th part of that order
(`eval.shard`, `eval.num_shards`).

For every part, at the closed state: render one view (camera frame: OpenCV), take the grasp
(`grasp: view` -> the grasp stage on that view, `grasp: handle` -> the ground-truth handle
grasp), initialise the direction from every direction method (estimated in the camera frame
at the grasp point, rotated to the world frame) and from the true direction rotated by each
`oracle_rotated_deg` angle (about a seeded random axis perpendicular to it), and run every
controller; a controller that ignores the initial direction (the oracle) runs once per part.
A failed view, grasp or direction is a failed rollout with its reason, never dropped. Each
part is classified once by the direction benchmark's protocol (`eval.protocol`,
vitacman.eval.protocol) on its view: the tables count the main set (fronts with a visible
handle, seen from the front); the other sets are reported apart.

Every finished part is written to `parts/<object>__<part>.json` (with a key of the settings):
a killed run resumes where it stopped; `merge_runs` merges the shards of a multirun.

Outputs: results.json (per method x controller: n, successes, rate, Wilson interval, failure
reasons, recoveries, time to success; success against initial direction error per controller
and joint type; failures by reason per controller), per_rollout.csv, table.md,
success_vs_error.png, opening_vs_error.png, rollout.gif (the first tacman rollout: the scene
and both pads' markers).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import zlib
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vitacman.assets.index import read_index
from vitacman.control import Recorder, RolloutConfig, RolloutWorld, handle_grasp, run_rollout
from vitacman.control.physics import centre_of_mass
from vitacman.data._atomic import write_bytes_atomic, write_json_atomic
from vitacman.eval.perceived import LINKS, Perception, PerceptionSettings, failed_link
from vitacman.eval.plots import opening_scatter_plot, success_rate_plot
from vitacman.eval.protocol import MAIN, Protocol, paired_handle_pixels, view_angle_deg
from vitacman.eval.stats import wilson_interval
from vitacman.eval.sweeps import sweep_label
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

COLUMNS = ["object_id", "category", "part", "joint_type", "hinge", "set", "perception",
           "method", "controller", "success", "reason", "link", "perception_flag",
           "detection_iou", "handle_overlap", "initial_error_deg", "opening",
           "opening_fraction", "target", "steps", "sim_time", "wall_time", "max_shear_mm",
           "max_twist_deg", "max_force", "recoveries", "markers"]
#: controllers whose rollout does not depend on the initial direction: run once per part
DIRECTION_FREE = ("oracle",)
#: the method name of a direction-free controller's rollout
ANY_DIRECTION = "any"
#: the prefix of the end-to-end rows' method names (eval.perception), and the perception of
#: the others
E2E, GROUND_TRUTH = "e2e:", "ground_truth"
#: without eval.perception: a failed rollout that began farther off than this (deg) fails at
#: the direction (vitacman.eval.perceived.failed_link)
DIRECTION_TOO_FAR = PerceptionSettings().direction_too_far_deg
#: eval keys that do not change a part's rollouts (left out of the resume key)
NOT_IN_KEY = ("progress", "shard", "num_shards", "max_parts", "gif", "name")


def rotated(direction: np.ndarray, angle_deg: float, rng: np.random.Generator) -> np.ndarray:
    """`direction` (3,) rotated by angle_deg about a random unit axis perpendicular to it."""
    axis = np.cross(direction, rng.normal(size=3))
    axis /= np.linalg.norm(axis)
    return axis_angle_to_matrix(axis, np.deg2rad(angle_deg)) @ direction


def joint_kind(part) -> str:
    """prismatic | side_hinge (a vertical revolute axis) | flap (a horizontal one: drop-down
    doors, lids), from the part's axis in the object frame (z up)."""
    if part.joint_type != "revolute":
        return part.joint_type
    axis = np.asarray(part.axis, np.float64)
    return "side_hinge" if abs(axis[2]) > 0.7 * np.linalg.norm(axis) else "flap"


def select_parts(index: Path, split: str | None, shard: int, num_shards: int,
                 max_parts: int | None, fronts: tuple[str, ...] = (),
                 categories: Sequence[str] | None = None,
                 fronts_only: bool = False) -> list[tuple[object, int]]:
    """(model, part id) of the split's objects (None: all; `categories`: only theirs): the
    parts whose semantic is one of `fronts` (the protocol's main-set classes) first, then the
    others (none with `fronts_only`), each round robin over the strata (category, joint kind)
    in sorted order; cut to max_parts, then this shard's every num_shards-th part; returned
    sorted by object (one scene per object)."""
    if not Path(index).exists():
        raise FileNotFoundError(f"no assets index at {index}: run vitacman-assets (and set "
                                "eval.assets_index=.../index.json)")
    if not 0 <= shard < num_shards:
        raise ValueError(f"eval.shard={shard} must be in [0, eval.num_shards={num_shards})")
    entries = [e for e in read_index(index) if split is None or e.split == split]
    if categories is not None:
        known = {e.model.category for e in entries}
        unknown = sorted(set(categories) - known)
        if unknown:
            raise ValueError(f"eval.categories: {unknown} have no {split!r} objects in {index} "
                             f"(its categories: {sorted(known)})")
        entries = [e for e in entries if e.model.category in categories]
    models = sorted((e.model for e in entries), key=lambda m: m.object_id)
    strata: dict[tuple[bool, str, str], list] = {}
    for m in models:
        for p in m.movable_parts:
            if fronts_only and p.semantic not in fronts:
                continue
            key = (p.semantic not in fronts, m.category, joint_kind(p))
            strata.setdefault(key, []).append((m, p.part_id))
    if not strata:
        raise ValueError(f"{index} has no {split!r} objects with movable parts")
    order = []
    for rest in (False, True):
        groups = [strata[k] for k in sorted(strata) if k[0] == rest]
        order += [g[i] for i in range(max(map(len, groups), default=0)) for g in groups
                  if i < len(g)]
    mine = (order[:max_parts] if max_parts else order)[shard::num_shards]
    return sorted(mine, key=lambda item: (item[0].object_id, item[1]))


def hinge_side(world: RolloutWorld, part_id: int, sign: float) -> str:
    """Where the part is hinged, seen from the front (the object frame's -x, z up): left |
    right | bottom | top for a revolute part, slide for a prismatic one."""
    part = world.model.part(part_id)
    if part.joint_type != "revolute":
        return "slide"
    joint = world.joint_world(part_id, sign)
    offset = centre_of_mass([world.scene.links[n] for n in part.links])[0] - joint["origin"]
    if joint_kind(part) == "side_hinge":
        return "right" if offset[1] > 0 else "left"  # +y is the viewer's left
    return "bottom" if offset[2] > 0 else "top"


def part_set(view: Mapping, part_id: int, truth_cam: np.ndarray, g_cam: np.ndarray,
             semantic: str, protocol: Protocol) -> str:
    """The protocol's set of the part on its view: "main" or the stress set's name."""
    handles = paired_handle_pixels(view["movable_image"], view["holdable_image"],
                                   protocol.min_handle_pixels, protocol.pairing_min_ratio)
    n_points = int((view["movable"] == part_id).sum())
    return protocol.reason(semantic, n_points, part_id in handles,
                           view_angle_deg(truth_cam, g_cam)) or MAIN


def part_rng(seed: int, object_id: str, part_id: int) -> np.random.Generator:
    """The part's own random stream (camera, rotations): the same in every shard and order."""
    return np.random.default_rng([int(seed), zlib.crc32(object_id.encode()), int(part_id)])


def settings_key(ev: Mapping, seed: int) -> str:
    """A hash of the settings that decide a part's rollouts (the resume key)."""
    kept = {k: v for k, v in ev.items() if k not in NOT_IN_KEY}
    payload = json.dumps({"seed": int(seed), "eval": kept}, sort_keys=True, default=str)
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


def method_direction(method, view: Mapping, part_id: int, grasp_cam: np.ndarray,
                     T_world_cam: np.ndarray) -> tuple[np.ndarray | None, str]:
    """One method's direction for part `part_id` of the view (points, normals, movable ids),
    estimated at grasp_cam (3,) camera frame: (direction (3,) world frame, "") or (None, why
    not)."""
    try:
        d, info = method.estimator.estimate(view["points"], view["normals"],
                                            view["movable"] == part_id,
                                            method.flow(view, part_id), grasp_cam)
    except ValueError as err:
        return None, f"direction: bad input: {err}"
    return ((T_world_cam[:3, :3] @ np.asarray(d, np.float64), "") if info["valid"]
            else (None, f"direction: {info['reason']}"))


def initial_directions(view: Mapping, part_id: int, grasp_cam: np.ndarray, methods: list,
                       truth_world: np.ndarray, angles: list[float], T_world_cam: np.ndarray,
                       rng: np.random.Generator) -> dict[str, tuple[np.ndarray | None, str]]:
    """method name -> (direction (3,) world frame, "") or (None, why not)."""
    out = {m.name: method_direction(m, view, part_id, grasp_cam, T_world_cam) for m in methods}
    for angle in angles:
        out[f"oracle_rotated_{angle:g}"] = (rotated(truth_world, angle, rng), "")
    return out


def run_part(world: RolloutWorld, part_id: int, cfg: Mapping, methods: list, gripper_cfg,
             rcfg: RolloutConfig, rng: np.random.Generator, recorder: Recorder | None,
             protocol: Protocol, perception: Perception | None = None) -> list[dict]:
    """Every (direction source, controller) rollout of one part: records for per_rollout.csv;
    with `perception`, the end-to-end rows too (`_perceived_rollouts`)."""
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

    names = direction_names(methods, cfg["oracle_rotated_deg"])
    directions = {n: (None, reason) for n in names}
    T_cam_world = np.linalg.inv(T_world_cam)
    if view is None:
        where = "no_view"
    elif T_world_hand is None and not (view["movable"] == part_id).any():
        where = "too_few_points"  # no grasp and none of the part's points: nothing to score
    else:  # the protocol's set, at the grasp point (the movable centroid without a grasp)
        g_world = (T_world_hand[:3, 3] if T_world_hand is not None else
                   T_world_cam[:3, :3] @ view["points"][view["movable"] == part_id].mean(0)
                   + T_world_cam[:3, 3])
        truth = joint_direction(part.joint_type, joint["axis"], joint["origin"], g_world, sign)
        g_cam = T_cam_world[:3, :3] @ g_world + T_cam_world[:3, 3]
        where = part_set(view, part_id, T_cam_world[:3, :3] @ truth, g_cam, part.semantic,
                         protocol)
    if not reason:
        directions = initial_directions(view, part_id, g_cam, methods, truth,
                                        list(cfg["oracle_rotated_deg"]), T_world_cam, rng)
    free = [c for c in cfg["controllers"] if c in DIRECTION_FREE]
    if free:  # the direction is not read: the truth
        directions[ANY_DIRECTION] = (None, reason) if reason else (truth, "")
    base = {"object_id": model.object_id, "category": model.category, "part": part_id,
            "joint_type": part.joint_type, "hinge": hinge_side(world, part_id, sign),
            "set": where, "perception": GROUND_TRUTH}
    hand = (T_world_hand, width)
    records = _rollouts(world, part_id, base, directions, cfg["controllers"], hand, rcfg,
                        gripper, recorder)
    if perception is not None and view is not None and where != "too_few_points":
        records += _perceived_rollouts(world, part_id, base, view, methods, cfg, perception,
                                       gripper_cfg, rcfg, T_world_cam)
    too_far = perception.settings.direction_too_far_deg if perception else DIRECTION_TOO_FAR
    for r in records:
        r["link"] = failed_link(r, too_far)
    return records


def _rollouts(world: RolloutWorld, part_id: int, base: dict, directions: dict,
              controllers: list[str], hand: tuple, rcfg: RolloutConfig, gripper,
              recorder: Recorder | None, extra: Mapping | None = None) -> list[dict]:
    """Every (direction source, controller) rollout of one part from the grasp `hand`
    (T_world_hand, width); records for per_rollout.csv, each with `extra`'s columns."""
    records = []
    for name, (direction, why) in directions.items():
        for controller in controllers:
            if (name == ANY_DIRECTION) != (controller in DIRECTION_FREE):
                continue
            row = {**base, **(extra or {}), "method": name, "controller": controller}
            if direction is None:
                records.append({**row, "success": False, "reason": why})
                continue
            record_this = recorder is not None and controller == "tacman" and not recorder.frames
            result = run_rollout(world, part_id, hand[0], hand[1], direction, controller,
                                 rcfg, gripper, recorder if record_this else None)
            r = result.as_dict()
            records.append({**row, **{k: r[k] for k in COLUMNS if k in r and k not in row},
                            "max_shear_mm": r["max_shear"] * 1e3,
                            "max_twist_deg": float(np.degrees(r["max_twist"]))})
    return records


def _perceived_rollouts(world: RolloutWorld, part_id: int, base: dict, view: Mapping,
                        methods: list, cfg: Mapping, perception: Perception, gripper_cfg,
                        rcfg: RolloutConfig, T_world_cam: np.ndarray) -> list[dict]:
    """The end-to-end rows of one part (methods `e2e:<name>` of eval.perception.methods): the
    grasp and every direction from the perceived masks (vitacman.eval.perceived), rolled out
    under every controller that reads the direction."""
    gripper, settings, home = gripper_cfg
    seen = perception.perceive(view, part_id, gripper, home, settings)
    chosen = [m for m in methods if m.name in cfg["perception"]["methods"]]
    if seen.reason:
        directions = {E2E + m.name: (None, seen.reason) for m in chosen}
    else:  # the view's points with the perceived part as part 1
        cloud = {"points": view["points"], "normals": view["normals"],
                 "movable": seen.movable.astype(np.int16)}
        directions = {E2E + m.name: method_direction(m, cloud, 1, seen.grasp.grasp_point,
                                                     T_world_cam) for m in chosen}
    hand = ((T_world_cam @ seen.grasp.T_cam_gripper, seen.grasp.width) if seen.grasp
            else (None, np.nan))
    extra = {"perception": perception.name, "perception_flag": seen.flag,
             "detection_iou": seen.iou, "handle_overlap": seen.handle_overlap}
    steered = [c for c in cfg["controllers"] if c not in DIRECTION_FREE]
    return _rollouts(world, part_id, base, directions, steered, hand, rcfg, gripper, None,
                     extra)


def direction_names(methods: list, angles, end_to_end=()) -> list[str]:
    """The direction sources of the table's rows: the methods, the rotated truths, then the
    end-to-end rows of the methods named in `end_to_end`."""
    return ([m.name for m in methods] + [f"oracle_rotated_{a:g}" for a in angles]
            + [E2E + m.name for m in methods if m.name in end_to_end])


def _rate_cell(rows: list[dict]) -> dict:
    k = sum(bool(r["success"]) for r in rows)
    low, high = wilson_interval(k, len(rows))
    return {"n": len(rows), "successes": k, "rate": k / len(rows) if rows else None,
            "wilson_low": low, "wilson_high": high}


def _reasons(rows: list[dict]) -> dict[str, int]:
    reasons: dict[str, int] = {}
    for r in rows:
        if not r["success"]:
            key = r["reason"].split(":")[0]
            reasons[key] = reasons.get(key, 0) + 1
    return dict(sorted(reasons.items()))


def _curve(rows: list[dict], edges: np.ndarray) -> dict:
    rows = [r for r in rows if np.isfinite(r.get("initial_error_deg", np.nan))]
    errors = np.array([r["initial_error_deg"] for r in rows], float)
    ok = np.array([bool(r["success"]) for r in rows], bool)
    which = np.digitize(errors, edges[1:-1]) if len(errors) else np.zeros(0, int)
    n = np.array([(which == b).sum() for b in range(len(edges) - 1)])
    s = np.array([ok[which == b].sum() for b in range(len(edges) - 1)])
    ci = np.array([wilson_interval(int(a), int(b)) for a, b in zip(s, n, strict=True)])
    return {"x": ((edges[:-1] + edges[1:]) / 2).tolist(), "n": n.tolist(),
            "successes": s.tolist(),
            "rate": [float(a / b) if b else None for a, b in zip(s, n, strict=True)],
            "low": ci[:, 0].tolist(), "high": ci[:, 1].tolist()}


def _stats(values: list[float]) -> dict:
    return ({"mean": float(np.mean(values)), "median": float(np.median(values))}
            if values else {"mean": None, "median": None})


def _links(rows: list[dict]) -> dict[str, int]:
    """Failures by their first failing link (`vitacman.eval.perceived.LINKS` order)."""
    links: dict[str, int] = {}
    for r in rows:
        if not r["success"]:
            links[r.get("link") or "other"] = links.get(r.get("link") or "other", 0) + 1
    return {k: links[k] for k in sorted(links, key=lambda k: (k not in LINKS,
                                                              LINKS.index(k) if k in LINKS
                                                              else 0, k))}


def end_to_end_cell(rows: list[dict], method: str, controller: str) -> dict:
    """An end-to-end row (`e2e:<m>` under `controller`) against its reference, the same
    method and controller with the ground-truth masks, part by part: both rows' successes, the
    parts only one of them opened and the two-sided exact McNemar p of the difference."""
    def by_part(name: str) -> dict:
        return {(r["object_id"], r["part"]): bool(r["success"]) for r in rows
                if r["method"] == name and r["controller"] == controller}

    e2e, reference = by_part(method), by_part(method[len(E2E):])
    common = sorted(set(e2e) & set(reference))
    only_e2e = sum(e2e[k] and not reference[k] for k in common)
    only_reference = sum(reference[k] and not e2e[k] for k in common)
    p = None
    if common:
        from scipy.stats import binomtest

        p = (float(binomtest(min(only_e2e, only_reference), only_e2e + only_reference).pvalue)
             if only_e2e + only_reference else 1.0)
    n = len(common)
    return {"reference": f"{method[len(E2E):]}/{controller}", "parts": n,
            "e2e_successes": sum(e2e[k] for k in common),
            "reference_successes": sum(reference[k] for k in common),
            "only_e2e": only_e2e, "only_reference": only_reference,
            "difference": ((only_e2e - only_reference) / n) if n else None, "mcnemar_p": p,
            "links": _links([r for r in rows if r["method"] == method
                             and r["controller"] == controller])}


def _outcome_stats(rows: list[dict]) -> dict:
    """Failure reasons and first failing links, recoveries (rollouts that ran) and time to
    success (s) of `rows`."""
    done = [r for r in rows if "opening_fraction" in r]
    return {"failure_reasons": _reasons(rows), "failure_links": _links(rows),
            "recoveries": _stats([r["recoveries"] for r in done]),
            "time_to_success_s": _stats([r["sim_time"] for r in rows if r["success"]])}


def _controller_stats(rows: list[dict]) -> dict:
    return {"rollouts": len(rows), "successes": sum(bool(r["success"]) for r in rows),
            **_outcome_stats(rows)}


def summarise(records: list[dict], methods: list[str], controllers: list[str],
              bins_deg: list[float]) -> dict:
    """Over the main set: per method x controller success
    counts, rates, Wilson intervals, failure reasons, recoveries and time to success (s); per
    controller (and per controller/joint type) the success rate in bins of the initial
    direction error; per controller the failures by reason; the part count of every set."""
    sets: dict[str, set] = {}
    for r in records:
        sets.setdefault(r.get("set", MAIN), set()).add((r["object_id"], r["part"]))
    scored = [r for r in records if r.get("set", MAIN) == MAIN]
    table = {}
    for m in [*methods, ANY_DIRECTION]:
        for c in controllers:
            if (m == ANY_DIRECTION) != (c in DIRECTION_FREE):
                continue
            rows = [r for r in scored if r["method"] == m and r["controller"] == c]
            fractions = [r["opening_fraction"] for r in rows if "opening_fraction" in r]
            table[f"{m}/{c}"] = {"method": m, "controller": c, **_rate_cell(rows),
                                 **_outcome_stats(rows),
                                 "mean_opening_fraction": _stats(fractions)["mean"]}
    edges = np.asarray(bins_deg, float)
    curves = {}
    for c in controllers:
        mine = [r for r in scored if r["controller"] == c
                and r.get("perception", GROUND_TRUTH) == GROUND_TRUTH]
        curves[c] = _curve(mine, edges)
        for jt in sorted({r["joint_type"] for r in mine}):
            curves[f"{c}/{jt}"] = _curve([r for r in mine if r["joint_type"] == jt], edges)
    return {"table": table, "success_vs_error": {"bins_deg": edges.tolist(), "curves": curves},
            "end_to_end": {key: end_to_end_cell(scored, key.split("/")[0], key.split("/")[1])
                           for key in table if key.startswith(E2E)},
            "by_controller": {c: _controller_stats([r for r in scored if r["controller"] == c])
                              for c in controllers},
            "sets": {k: len(v) for k, v in sorted(sets.items())}}


def _cell(s: dict) -> str:
    return ("–" if not s["n"] else f"{100 * s['rate']:.0f}% ({100 * s['wilson_low']:.0f}–"
            f"{100 * s['wilson_high']:.0f}) {s['successes']}/{s['n']}")


def _share(k: int, n: int) -> str:
    return f"{100 * k / n:.0f}% ({k})" if n else "–"


def markdown_table(summary: dict, methods: list[str], controllers: list[str],
                   skipped: dict[str, str]) -> str:
    sets = summary["sets"]
    scope = (f"the main set: {sets.get(MAIN, 0)} parts (fronts with a visible handle seen from "
             "the front); apart: " + (", ".join(f"{k} {n}" for k, n in sets.items() if k != MAIN)
                                      or "none"))
    steered = [c for c in controllers if c not in DIRECTION_FREE]
    lines = ["### Rollout success rate (95% Wilson interval), successes / rollouts", "",
             f"Scored: {scope}.", "",
             "| direction | " + " | ".join(steered) + " |", "|---|" + "---|" * len(steered)]
    for m in methods:
        lines.append(f"| {m} | " + " | ".join(_cell(summary["table"][f"{m}/{c}"])
                                               for c in steered) + " |")
    for c in controllers:
        if c in DIRECTION_FREE:
            lines += ["", f"The {c} controller (ignores the initial direction): "
                      f"{_cell(summary['table'][f'{ANY_DIRECTION}/{c}'])}."]
    curves = summary["success_vs_error"]["curves"]
    edges = summary["success_vs_error"]["bins_deg"]
    lines += ["", "### Success against the initial direction error (rate, n)", "",
              "| controller | " + " | ".join(f"{a:g}–{b:g}" for a, b in zip(edges[:-1], edges[1:],
                                                                        strict=True)) + " |",
              "|---|" + "---|" * (len(edges) - 1)]
    for name, c in curves.items():
        cells = [f"{100 * r:.0f}% ({n})" if n else "–" for r, n in zip(c["rate"], c["n"],
                                                                       strict=True)]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "### Failures by reason, recoveries and time to success", "",
              "| controller | rollouts | failures by reason | recoveries (mean) | "
              "time to success (median s) |", "|---|---|---|---|---|"]
    for c in controllers:
        st = summary["by_controller"][c]
        why = ", ".join(f"{k} {v}" for k, v in st["failure_reasons"].items()) or "none"
        rec, t = st["recoveries"]["mean"], st["time_to_success_s"]["median"]
        lines.append(f"| {c} | {st['rollouts']} | {why} | "
                     + ("–" if rec is None else f"{rec:.1f}") + " | "
                     + ("–" if t is None else f"{t:.1f}") + " |")
    if summary.get("end_to_end"):
        lines += ["", "### End to end from the rendered view, against the ground-truth masks",
                  "", "Part by part (main set): the end-to-end row's successes, its reference's "
                  "(the same direction method and controller on the simulator's part masks), "
                  "the parts only one opened, the exact McNemar p, and the end-to-end "
                  "failures by their first failing link.", "",
                  "| row | parts | end to end | ground-truth masks | only e2e / only reference "
                  "| McNemar p | failures by first link |", "|---|---|---|---|---|---|---|"]
        for key, e in summary["end_to_end"].items():
            n = e["parts"]
            p = "–" if e["mcnemar_p"] is None else f"{e['mcnemar_p']:.2g}"
            links = ", ".join(f"{k} {v}" for k, v in e["links"].items()) or "none"
            lines.append(f"| {key} | {n} | {_share(e['e2e_successes'], n)} | "
                         f"{_share(e['reference_successes'], n)} | {e['only_e2e']} / "
                         f"{e['only_reference']} | {p} | {links} |")
    lines += ["", "Failures by reason, per direction and controller:", ""]
    for key, s in summary["table"].items():
        if s["failure_reasons"]:
            lines.append(f"- {key}: " + ", ".join(f"{r} {n}" for r, n in
                                                 s["failure_reasons"].items()))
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


def part_file(out_dir: Path, object_id: str, part_id: int) -> Path:
    return Path(out_dir) / "parts" / f"{object_id}__{part_id}.json"


def write_outputs(records: list[dict], header: Mapping, out_dir: Path) -> list[Path]:
    """results.json, per_rollout.csv, table.md and the plots of `records`; `header`: the
    run's description (methods, controllers, error_bins_deg, skipped_methods, ...)."""
    names, controllers = list(header["methods"]), list(header["controllers"])
    summary = summarise(records, names, controllers, list(header["error_bins_deg"]))
    parts = {(r["object_id"], r["part"]) for r in records}
    results = {**summary, **header, "parts": len(parts), "rollouts": len(records),
               "wall_time": float(sum(r.get("wall_time", 0.0) for r in records)),
               "sim_time": float(sum(r.get("sim_time", 0.0) for r in records))}
    curves = summary["success_vs_error"]["curves"]
    scored = [r for r in records if r.get("set", MAIN) == MAIN and "opening_fraction" in r
              and np.isfinite(r.get("initial_error_deg", np.nan))]
    out_dir.mkdir(parents=True, exist_ok=True)
    return [write_json_atomic(out_dir / "results.json", results),
            write_bytes_atomic(out_dir / "per_rollout.csv", per_rollout_csv(records).encode()),
            write_bytes_atomic(out_dir / "table.md", markdown_table(
                summary, names, controllers, header.get("skipped_methods", {})).encode()),
            success_rate_plot({c: {k: np.asarray(v, float) for k, v in curve.items()}
                               for c, curve in curves.items()},
                              out_dir / "success_vs_error.png",
                              title="rollout success vs initial direction error (main set)"),
            opening_scatter_plot({c: (np.array([r["initial_error_deg"] for r in scored
                                                if r["controller"] == c]),
                                      np.array([r["opening"] / r["target"] if r["target"] > 0
                                                else 0.0 for r in scored
                                                if r["controller"] == c]))
                                  for c in controllers if c not in DIRECTION_FREE},
                                 out_dir / "opening_vs_error.png")]


def merge_runs(folders: list[Path], out_dir: Path) -> dict[str, Path]:
    """Merge the part records of shard runs (their `parts/` and results.json): one set of
    outputs per label (`sweep_label`), in out_dir (one label) or out_dir/<label> (several,
    e.g. gravity on and off); ValueError when the shards of one label ran with different
    settings. Returns {label: folder}."""
    groups: dict[str, list[Path]] = {}
    for folder in folders:
        groups.setdefault(sweep_label(folder), []).append(Path(folder))
    written = {}
    for label, members in sorted(groups.items()):
        records, headers = [], []
        for folder in members:
            headers.append(json.loads((folder / "results.json").read_text()))
            for f in sorted((folder / "parts").glob("*.json")):
                records += json.loads(f.read_text())["records"]
        keys = {h.get("settings_key") for h in headers}
        if len(keys) > 1:
            raise ValueError(f"the runs {[str(f) for f in members]} used different settings "
                             f"({sorted(map(str, keys))}); only shards of one table merge")
        header = {k: v for k, v in headers[0].items() if k in HEADER_KEYS}
        header.update(shard=None, num_shards=len(members), label=label)
        target = Path(out_dir) if len(groups) == 1 else Path(out_dir) / label.replace("/", "_")
        write_outputs(records, header, target)
        written[label] = target
    return written


#: results.json keys that describe the run (copied when shards are merged)
HEADER_KEYS = ("methods", "controllers", "error_bins_deg", "skipped_methods", "grasp", "split",
               "shard", "num_shards", "settings_key", "hparams", "physics", "perception")


def perception_methods(ev: Mapping) -> list[str]:
    return list((ev.get("perception") or {}).get("methods") or [])


def make_perception(cfg: Mapping, methods: list) -> Perception | None:
    """The end-to-end chain of `eval.perception` (None where it is not enabled); ValueError
    when it names a method that is not run or one fed the simulator's flow."""
    if not cfg.get("enabled"):
        return None
    built = {m.name: m for m in methods}
    for name in cfg.get("methods") or []:
        if name not in built:
            raise ValueError(f"eval.perception.methods: {name!r} is not among the methods run "
                             f"({sorted(built)}); a learned one needs its checkpoint")
        if built[name].flow_source == "ground_truth":
            raise ValueError(f"eval.perception.methods: {name!r} reads the simulator's flow of "
                             "the view's true part, not a perceived one")
    settings = PerceptionSettings(**{k: cfg[k] for k in PerceptionSettings.__dataclass_fields__
                                     if k in cfg})
    return Perception(cfg.get("detector") or {}, cfg.get("mask") or {}, settings)


def run_eval(cfg, out_dir: Path) -> str:
    """Run the rollouts of cfg.eval (reusing the parts a killed run finished), write the
    outputs; returns the table and the paths."""
    from dataclasses import asdict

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
    protocol = Protocol.from_config(ev.get("protocol") or {})
    perception = make_perception(ev.get("perception") or {}, methods)
    gripper_cfg = load_gripper_config(ev["gripper"])
    items = select_parts(Path(ev["assets_index"]), ev["split"], int(ev["shard"]),
                         int(ev["num_shards"]), ev.get("max_parts"), protocol.fronts,
                         ev.get("categories"), bool(ev.get("fronts_only")))
    render = RenderSettings(**ev["render"])
    configure_renderer(render)
    gif = ev["gif"]
    recorder = (Recorder(int(gif["every"]), int(gif["width"]), int(gif["height"]))
                if gif["enabled"] else None)
    key = settings_key(ev, int(cfg.seed))
    records, world, resumed = [], None, 0
    for model, part_id in tqdm(items, desc="rollouts", unit="part",
                               disable=not ev["progress"]):
        done = part_file(out_dir, model.object_id, part_id)
        if done.is_file() and json.loads(done.read_text()).get("key") == key:
            records += json.loads(done.read_text())["records"]
            resumed += 1
            continue
        if world is None or world.model.object_id != model.object_id:
            world = RolloutWorld(model, rcfg, render)
        rng = part_rng(int(cfg.seed), model.object_id, part_id)
        mine = run_part(world, part_id, ev, methods, gripper_cfg, rcfg, rng, recorder,
                        protocol, perception)
        write_json_atomic(done, {"key": key, "records": mine})
        records += mine

    names = direction_names(methods, ev["oracle_rotated_deg"],
                            perception_methods(ev) if perception else ())
    header = {"methods": names, "controllers": list(ev["controllers"]),
              "error_bins_deg": list(ev["error_bins_deg"]), "skipped_methods": skipped,
              "grasp": ev["grasp"], "split": ev["split"], "shard": int(ev["shard"]),
              "num_shards": int(ev["num_shards"]), "settings_key": key,
              "physics": asdict(rcfg.physics), "resumed_parts": resumed,
              "perception": perception.name if perception else None}
    paths = write_outputs(records, header, out_dir)
    if recorder is not None and recorder.frames:
        paths.append(recorder.save(out_dir / "rollout.gif", fps=float(ev["gif"]["fps"])))
    summary = json.loads((out_dir / "results.json").read_text())
    for logger in (instantiate(c) for c in (cfg.get("logger") or {}).values()):
        logger.log_metrics({f"rollout/{k}/rate": s["rate"] for k, s in summary["table"].items()
                            if s["rate"] is not None})
        logger.save()
    return ((out_dir / "table.md").read_text()
            + f"\nvitacman-eval: {len(items)} parts ({resumed} resumed), {len(records)} "
            + f"rollouts; outputs in {out_dir}: " + ", ".join(Path(p).name for p in paths))
