"""The direction-estimation benchmark: every method on every (view, movable part) of a split.

Protocol (the paper's): the grasp point g is the movable region's centroid (also reported at
the handle, the holdable centroid); the truth is the joint's instantaneous direction at g
(`joint_direction` with the view's recorded joint, in camera frame); the error is the angle
between a method's direction and the truth, in degrees. A method that returns no valid
direction on a sample is counted as a failure with its reason, never dropped silently; paired
tests use the samples where both methods succeeded.
"""

from __future__ import annotations

import csv
import io
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vitacman.data import ViewDataset
from vitacman.data._atomic import write_bytes_atomic, write_json_atomic
from vitacman.direction import DirectionEstimator
from vitacman.eval.plots import violin_plot
from vitacman.eval.stats import paired_test, stars, summarize
from vitacman.geometry import joint_direction

GRASPS = ("centroid", "handle")
JOINT_NAMES = {0: "revolute", 1: "prismatic"}
FIELDS = ["points", "normals", "movable", "holdable", "flows",
          "joint_type", "joint_axis", "joint_origin", "open_sign", "visible_points"]

# flow(view, k) -> (N, 3) flow of part k for the view's points, or None for flow-free methods
FlowSource = Callable[[Mapping, int], np.ndarray | None]


class MethodUnavailable(RuntimeError):
    """A method that cannot run here (e.g. no trained checkpoint); reported, not fatal."""


@dataclass
class Method:
    name: str
    estimator: DirectionEstimator
    flow: FlowSource


def ground_truth_flow(view: Mapping, k: int) -> np.ndarray:
    return view["flows"][k - 1]


def no_flow(view: Mapping, k: int) -> None:
    return None


def part_items(dataset: ViewDataset, min_points: int) -> Iterator[tuple[Mapping, int]]:
    """(view, k) for every movable part k of every view with at least min_points points."""
    for i in range(len(dataset)):
        view = dataset[i]
        for k in range(1, len(view["joint_type"]) + 1):
            if int((view["movable"] == k).sum()) >= min_points:
                yield view, k


def grasp_point(view: Mapping, k: int, grasp: str) -> np.ndarray | None:
    """The movable centroid, or the handle (holdable) centroid; None when k has no handle."""
    mask = (view["movable"] == k) if grasp == "centroid" else (view["holdable"] == k)
    return view["points"][mask].astype(np.float64).mean(0) if mask.any() else None


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b)), np.dot(a, b))))


def run_methods(dataset: ViewDataset, methods: list[Method], min_points: int = 50,
                progress: bool = True) -> tuple[list[dict], dict[str, float]]:
    """Per (view, part) records with, for each grasp and method, the error or the failure
    reason; and the seconds each method spent."""
    records, seconds = [], {m.name: 0.0 for m in methods}
    items = part_items(dataset, min_points)
    for view, k in tqdm(items, desc="direction eval", unit="part", disable=not progress):
        t = int(view["joint_type"][k - 1])
        record = {"sample_id": f"{view['sample_id']}/part{k}", "category": view["category"],
                  "joint_type": JOINT_NAMES[t], "errors": {}, "failures": {}}
        movable = view["movable"] == k
        for grasp in GRASPS:
            g = grasp_point(view, k, grasp)
            if g is None:
                continue
            truth = joint_direction(JOINT_NAMES[t], view["joint_axis"][k - 1].astype(np.float64),
                                    view["joint_origin"][k - 1].astype(np.float64), g,
                                    float(view["open_sign"][k - 1]))
            if not np.any(truth):
                continue  # g on the rotation axis: no direction to compare with
            for method in methods:
                start = time.perf_counter()
                try:
                    direction, info = method.estimator.estimate(
                        view["points"], view["normals"], movable, method.flow(view, k), g)
                    reason = "" if info["valid"] else info["reason"]
                except ValueError as err:
                    direction, reason = None, f"bad input: {err}"
                seconds[method.name] += time.perf_counter() - start
                key = (grasp, method.name)
                if reason:
                    record["failures"][key] = reason
                else:
                    record["errors"][key] = angle_deg(direction, truth)
        records.append(record)
    return records, seconds


def _errors(records, grasp, name, subset=None) -> np.ndarray:
    return np.array([r["errors"][(grasp, name)] for r in records
                     if (grasp, name) in r["errors"] and (subset is None or subset(r))])


def analyse(records: list[dict], names: list[str], reference: str | None) -> dict:
    """results.json content: per grasp, per method summaries and failures, pairwise tests of
    the reference against every other method, breakdowns by category and joint type."""
    out = {"reference": reference, "grasps": {}}
    for grasp in GRASPS:
        per_method = {}
        for name in names:
            failed = [r["failures"][(grasp, name)] for r in records
                      if (grasp, name) in r["failures"]]
            reasons: dict[str, int] = {}
            for reason in failed:
                reasons[reason] = reasons.get(reason, 0) + 1
            per_method[name] = {**summarize(_errors(records, grasp, name)),
                                "failures": len(failed), "failure_reasons": reasons}
        pairs = {}
        if reference in names:
            for name in names:
                if name == reference:
                    continue
                both = [r for r in records if (grasp, reference) in r["errors"]
                        and (grasp, name) in r["errors"]]
                pairs[f"{reference}_vs_{name}"] = paired_test(
                    np.array([r["errors"][(grasp, reference)] for r in both]),
                    np.array([r["errors"][(grasp, name)] for r in both]))
        breakdown = {}
        for key in ("category", "joint_type"):
            groups = sorted({r[key] for r in records})
            breakdown[key] = {
                g: {name: summarize(_errors(records, grasp, name, lambda r, g=g, key=key:
                                            r[key] == g)) for name in names}
                for g in groups
            }
        out["grasps"][grasp] = {"methods": per_method, "pairs": pairs, "breakdown": breakdown}
    return out


def _cell(summary: dict) -> str:
    return f"{summary['mean_deg']:.2f} ± {summary['std_deg']:.2f}" if summary.get("n") else "–"


def markdown_table(results: dict, names: list[str], skipped: dict[str, str]) -> str:
    """The paper's layout (mean ± std in degrees, best in bold) per grasp point, with n,
    failures and the breakdowns."""
    lines = []
    for grasp, res in results["grasps"].items():
        methods = res["methods"]
        ran = [n for n in names if methods[n].get("n")]
        best = min(ran, key=lambda n: methods[n]["mean_deg"]) if ran else None
        cells = [f"**{_cell(methods[n])}**" if n == best else _cell(methods[n]) for n in names]
        lines += [f"### Direction error at the {grasp} grasp point (deg)", "",
                  "| " + " | ".join(names) + " |", "|" + "---|" * len(names),
                  "| " + " | ".join(cells) + " |",
                  "| " + " | ".join(f"median {methods[n]['median_deg']:.2f}"
                                    if methods[n].get("n") else "–" for n in names) + " |",
                  "| " + " | ".join(f"n={methods[n].get('n', 0)}, failed {methods[n]['failures']}"
                                    for n in names) + " |", ""]
        if res["pairs"]:
            lines += ["| pair | mean diff (95% CI) | t | p (t, one-sided) | p (Wilcoxon) | |",
                      "|---|---|---|---|---|---|"]
            for pair, p in res["pairs"].items():
                if p["t"] is None:
                    lines.append(f"| {pair} | too few paired samples (n={p['n']}) | | | | |")
                    continue
                lines.append(f"| {pair} | {p['mean_diff_deg']:.2f} ({p['ci_low_deg']:.2f}, "
                             f"{p['ci_high_deg']:.2f}) | {p['t']:.2f} | {p['p_t']:.2e} | "
                             f"{p['p_wilcoxon']:.2e} | {stars(p['p_t'])} |")
            lines.append("")
        for key, groups in res["breakdown"].items():
            lines += [f"By {key.replace('_', ' ')}:", "", "| " + key + " | " + " | ".join(names)
                      + " |", "|" + "---|" * (len(names) + 1)]
            for group, per in groups.items():
                lines.append(f"| {group} | " + " | ".join(_cell(per[n]) for n in names) + " |")
            lines.append("")
    for name, reason in skipped.items():
        lines.append(f"- `{name}` did not run: {reason}")
    return "\n".join(lines) + "\n"


def per_sample_csv(records: list[dict], names: list[str]) -> str:
    """sample id, category, joint type, and per grasp and method the error (deg) or the
    failure reason."""
    columns = [f"{g}:{n}" for g in GRASPS for n in names]
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(["sample_id", "category", "joint_type", *columns])
    for r in records:
        row = []
        for g in GRASPS:
            for n in names:
                if (g, n) in r["errors"]:
                    row.append(f"{r['errors'][(g, n)]:.4f}")
                else:
                    row.append(f"failed: {r['failures'][(g, n)]}" if (g, n) in r["failures"]
                               else "")
        writer.writerow([r["sample_id"], r["category"], r["joint_type"], *row])
    return buf.getvalue()


def write_outputs(out_dir: Path, records: list[dict], results: dict, names: list[str],
                  skipped: dict[str, str]) -> dict[str, Path]:
    """results.json, per_sample.csv, table.md and one violin plot per grasp point."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"results": out_dir / "results.json", "per_sample": out_dir / "per_sample.csv",
             "table": out_dir / "table.md"}
    write_json_atomic(paths["results"], {**results, "skipped_methods": skipped})
    write_bytes_atomic(paths["per_sample"], per_sample_csv(records, names).encode())
    write_bytes_atomic(paths["table"], markdown_table(results, names, skipped).encode())
    reference = results["reference"]
    for grasp in GRASPS:
        errors = {n: _errors(records, grasp, n) for n in names}
        p = {n: results["grasps"][grasp]["pairs"].get(f"{reference}_vs_{n}", {}).get("p_t")
             for n in names}
        name = "violin.png" if grasp == "centroid" else f"violin_{grasp}.png"
        paths[f"violin_{grasp}"] = violin_plot(errors, reference, p, out_dir / name,
                                               title=f"grasp point: {grasp}")
    return paths


def open_split(manifest: Path, split: str) -> ViewDataset:
    """The views of one split of a built dataset, with a clear error when there are none."""
    if not Path(manifest).exists():
        raise FileNotFoundError(f"no dataset manifest at {manifest}: build one with "
                                "vitacman-build (and set eval.dataset=.../manifest.json)")
    dataset = ViewDataset(manifest, fields=FIELDS, split=split)
    if len(dataset) == 0:
        raise ValueError(f"{manifest} has no {split!r} views")
    return dataset


def metrics_for_logger(results: dict) -> dict[str, float]:
    """Flat scalars (method means, medians, failures, pair p-values) for a Lightning logger."""
    flat = {}
    for grasp, res in results["grasps"].items():
        for name, s in res["methods"].items():
            for key in ("mean_deg", "median_deg", "failures"):
                if key in s:
                    flat[f"direction/{grasp}/{name}/{key}"] = float(s[key])
        for pair, p in res["pairs"].items():
            if p["p_t"] is not None:
                flat[f"direction/{grasp}/{pair}/p_t"] = p["p_t"]
    return flat


def run_eval(cfg, out_dir: Path) -> str:
    """`vitacman-eval eval=direction`: run, analyse, write the outputs, log; the table + paths."""
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    from vitacman.eval.methods import build_methods

    methods, skipped = build_methods(OmegaConf.to_container(cfg.eval.methods, resolve=True))
    dataset = open_split(Path(cfg.eval.dataset), cfg.eval.split)
    names = [m.name for m in methods]
    reference = cfg.eval.reference if cfg.eval.reference in names else None
    records, seconds = run_methods(dataset, methods, cfg.eval.min_points, bool(cfg.eval.progress))
    results = {**analyse(records, names, reference), "seconds": seconds, "parts": len(records)}
    paths = write_outputs(out_dir, records, results, names, skipped)
    for logger in (instantiate(c) for c in (cfg.get("logger") or {}).values()):
        logger.log_metrics(metrics_for_logger(results))
        logger.save()
    return ((out_dir / "table.md").read_text()
            + f"\nvitacman-eval: {len(records)} parts; outputs in {out_dir}: "
            + ", ".join(p.name for p in paths.values()))
