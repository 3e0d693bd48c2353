"""The direction-estimation benchmark: every method on every (view, movable part) of a split.

Protocol (the paper's): the grasp point g is the movable region's centroid (also reported at
the handle, the holdable centroid); the truth is the joint's instantaneous direction at g
(`joint_direction` with the view's recorded joint, in camera frame); the error is the angle
between a method's direction and the truth, in degrees. The main table holds the samples the
paper's data holds (`vitacman.eval.protocol`: GAPartNet movable fronts with a visible handle,
seen from the front); every other sample is scored too and reported in the stress set of its
exclusion reason. A method that returns no valid direction on a sample is counted as a failure
with its reason, never dropped silently; paired tests use the samples where both methods
succeeded.
"""

from __future__ import annotations

import csv
import io
import pickle
import time
import zlib
from collections.abc import Iterator, Mapping
from dataclasses import asdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vitacman.data import ViewDataset
from vitacman.data._atomic import write_bytes_atomic, write_json_atomic
from vitacman.data.schema import semantic_labels
from vitacman.direction import VitacmanEstimator
from vitacman.eval.flow_diagnosis import (
    diagnosis_markdown,
    estimate_stats,
    flow_per_sample_csv,
    flow_stats,
    group_table,
    large_error_summary,
    open_fraction,
    per_sample_rows,
)
from vitacman.eval.methods import Method, build_methods
from vitacman.eval.plots import binned_error_plot, scatter_panels, violin_plot
from vitacman.eval.protocol import MAIN, REASONS, Protocol, paired_handle_pixels, view_angle_deg
from vitacman.eval.selection import selected_params
from vitacman.eval.stats import paired_test, stars, summarize
from vitacman.eval.sweeps import sweep_label
from vitacman.geometry import joint_direction, knn_indices

GRASPS = ("centroid", "handle")
JOINT_NAMES = {0: "revolute", 1: "prismatic"}
FIELDS = ["points", "normals", "movable", "holdable", "flows", "movable_image",
          "holdable_image", "joint_type", "joint_axis", "joint_origin", "open_sign",
          "part_semantic", "qpos", "joint_limits"]
#: view-angle bins (deg) of the error-against-view-angle plot and table
VIEW_ANGLE_BINS = (0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 90.0, 180.0)
#: the sets of the view-angle plot: the fronts, whatever their view angle or handle
FRONT_SETS = (MAIN, "no_visible_handle", "grazing_or_back_view")


#: the per-point fields of a view (first axis N; `flows` is (K, N, 3))
POINT_FIELDS = ("points", "normals", "movable", "holdable")


def view_seed(seed: int, sample_id: str) -> list[int]:
    """The generator seed of one view's scored subsample: the eval seed and a stable hash of
    the view's id, so a view is scored on the same points in any dataset that holds it."""
    return [int(seed), zlib.crc32(str(sample_id).encode())]


def points_crc(points: np.ndarray) -> str:
    """A fingerprint of the points a sample was scored on ((P, 3), as float32): eval=compare
    pairs two runs' samples only where it is equal."""
    return f"{zlib.crc32(np.ascontiguousarray(points, np.float32).tobytes()):08x}"


def subsample_view(view: Mapping, max_points: int, seed: int | list[int]) -> Mapping:
    """The view with at most `max_points` of its points (a seeded random subset, in order);
    images and joints unchanged. Every method then scores the same points."""
    n = len(view["points"])
    if n <= max_points:
        return view
    keep = np.sort(np.random.default_rng(seed).choice(n, max_points, replace=False))
    out = dict(view)
    for name in POINT_FIELDS:
        out[name] = view[name][keep]
    out["flows"] = view["flows"][:, keep]
    return out


def shard_views(n_views: int, shard: int, num_shards: int) -> range:
    """The views of shard `shard` of `num_shards`: a contiguous block of the split's order, so
    that the shards' records, joined in shard order, are the records of one whole run."""
    if not 0 <= shard < num_shards:
        raise ValueError(f"eval.shard={shard} must be in [0, eval.num_shards={num_shards})")
    return range(n_views * shard // num_shards, n_views * (shard + 1) // num_shards)


def part_items(dataset: ViewDataset, protocol: Protocol, max_points: int | None = None,
               seed: int = 0, views: range | None = None
               ) -> Iterator[tuple[Mapping, int, dict[int, int]]]:
    """(view, k, the view's paired handle pixels {part: pixels}) for every movable part k with
    at least one point in the view's cloud; `max_points`: each view cut to that many points
    first (`subsample_view`, seeded by `seed` and the view's id: `view_seed`); `views`: only
    these views (`shard_views`), else all."""
    for i in views if views is not None else range(len(dataset)):
        view = dataset[i]
        if max_points is not None:
            view = subsample_view(view, max_points, view_seed(seed, view["sample_id"]))
        handles = paired_handle_pixels(view["movable_image"], view["holdable_image"],
                                       protocol.min_handle_pixels, protocol.pairing_min_ratio)
        for k in range(1, len(view["joint_type"]) + 1):
            if (view["movable"] == k).any():
                yield view, k, handles


def grasp_point(view: Mapping, k: int, grasp: str) -> np.ndarray | None:
    """The movable centroid, or the handle (holdable) centroid; None when k has no handle."""
    mask = (view["movable"] == k) if grasp == "centroid" else (view["holdable"] == k)
    return view["points"][mask].astype(np.float64).mean(0) if mask.any() else None


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b)), np.dot(a, b))))


def truth_at(view: Mapping, k: int, g: np.ndarray) -> np.ndarray:
    """The true opening direction (3,) of part k at g, camera frame (zero on a rotation axis)."""
    return joint_direction(JOINT_NAMES[int(view["joint_type"][k - 1])],
                           view["joint_axis"][k - 1].astype(np.float64),
                           view["joint_origin"][k - 1].astype(np.float64), g,
                           float(view["open_sign"][k - 1]))


class SharedNeighbours:
    """One neighbour search per part for its local-fit estimators (`VitacmanEstimator` and
    the oracle, each at its own k): the nearest points up to the largest k, searched on first
    use, each estimator reading its first k (the same neighbourhoods as a search of its own)."""

    def __init__(self, part_points: np.ndarray, methods: list[Method]) -> None:
        fits = [m.estimator.k for m in methods if isinstance(m.estimator, VitacmanEstimator)]
        self.points = part_points
        self.k = min(max(fits), len(part_points)) if len(fits) > 1 else 0
        self.neighbours: np.ndarray | None = None

    def kwargs(self, estimator) -> dict:
        """`estimate_many`'s keyword arguments for this estimator: the shared search or none."""
        if self.k < 3 or not isinstance(estimator, VitacmanEstimator):
            return {}
        if self.neighbours is None:
            self.neighbours = knn_indices(self.points.astype(np.float64), self.k)
        return {"neighbours": self.neighbours}


def run_methods(dataset: ViewDataset, methods: list[Method], protocol: Protocol | None = None,
                progress: bool = True, diagnose_flow: bool = False, only_main: bool = False,
                max_points: int | None = None, seed: int = 0, views: range | None = None
                ) -> tuple[list[dict], dict[str, float]]:
    """Per (view, part) records with the protocol's attributes (semantic class, points, handle
    pixels, view angle at the centroid, `set`: "main" or the exclusion reason) and, for each
    grasp and method, the error or the failure reason; and the seconds each method spent
    ({method: {"flow": s, "estimate": s}}: its network passes or flow lookup, its estimator).
    `diagnose_flow`: also `flow`: {network method: `flow_stats` against the true flow};
    `only_main`: estimate on the main table's samples only (the others are listed, not scored:
    a study's objective reads the main table alone); `max_points`, `views`: see
    `part_items`."""
    protocol = protocol or Protocol()
    records, seconds = [], {m.name: {"flow": 0.0, "estimate": 0.0} for m in methods}
    for view, k, handles in tqdm(part_items(dataset, protocol, max_points, seed, views),
                                 desc="direction eval",
                                 unit="part", disable=not progress):
        movable = view["movable"] == k
        semantic = semantic_labels(view["part_semantic"])[k - 1]
        centroid = grasp_point(view, k, "centroid")
        angle = view_angle_deg(truth_at(view, k, centroid), centroid)
        n_points = int(movable.sum())
        record = {"sample_id": f"{view['sample_id']}/part{k}", "category": view["category"],
                  "joint_type": JOINT_NAMES[int(view["joint_type"][k - 1])],
                  "semantic": semantic, "n_points": n_points,
                  "points_crc": points_crc(view["points"][movable]),
                  "handle_pixels": handles.get(k, 0), "view_angle_deg": angle,
                  "set": protocol.reason(semantic, n_points, k in handles, angle) or MAIN,
                  "open_fraction": (open_fraction(view["qpos"][k - 1], view["joint_limits"][k - 1])
                                    if "qpos" in view else float("nan")),
                  "errors": {}, "failures": {}, "flow": {}}
        if only_main and record["set"] != MAIN:
            records.append(record)
            continue
        flows: dict[str, np.ndarray | None | ValueError] = {}
        for method in methods:  # a part's flow does not depend on the grasp point
            start = time.perf_counter()
            try:
                flows[method.name] = method.flow(view, k)
            except ValueError as err:  # scored below as a failure on this part
                flows[method.name] = err
            seconds[method.name]["flow"] += time.perf_counter() - start
            if (diagnose_flow and method.flow_source == "network"
                    and not isinstance(flows[method.name], ValueError)):
                joint = ((view["joint_axis"][k - 1], view["joint_origin"][k - 1])
                         if record["joint_type"] == "revolute" else None)
                record["flow"][method.name] = flow_stats(
                    view["points"][movable], flows[method.name][movable],
                    view["flows"][k - 1][movable], centroid, view["normals"][movable], joint)
        targets = {}  # grasp -> (grasp point, the true direction there)
        for grasp in GRASPS:
            g = grasp_point(view, k, grasp)
            if g is None:
                continue
            truth = truth_at(view, k, g)
            if np.any(truth):  # else g is on the rotation axis: no direction to compare with
                targets[grasp] = (g, truth)
        if not targets:
            records.append(record)
            continue
        shared = SharedNeighbours(view["points"][movable], methods)
        for method in methods:
            start = time.perf_counter()
            try:
                if isinstance(flows[method.name], ValueError):
                    raise flows[method.name]
                estimates = method.estimator.estimate_many(
                    view["points"], view["normals"], movable, flows[method.name],
                    [g for g, _ in targets.values()], **shared.kwargs(method.estimator))
                outcomes = [("" if info["valid"] else info["reason"], d) for d, info in estimates]
                if method.name in record["flow"] and "centroid" in targets:  # diagnose_flow
                    _, info = estimates[list(targets).index("centroid")]
                    record["flow"][method.name].update(
                        estimate_stats(info, targets["centroid"][1]))
            except ValueError as err:
                outcomes = [(f"bad input: {err}", None)] * len(targets)
            seconds[method.name]["estimate"] += time.perf_counter() - start
            for (grasp, (_, truth)), (reason, direction) in zip(targets.items(), outcomes,
                                                                 strict=True):
                if reason:
                    record["failures"][(grasp, method.name)] = reason
                else:
                    record["errors"][(grasp, method.name)] = angle_deg(direction, truth)
        records.append(record)
    return records, seconds


def _errors(records, grasp, name, subset=None) -> np.ndarray:
    return np.array([r["errors"][(grasp, name)] for r in records
                     if (grasp, name) in r["errors"] and (subset is None or subset(r))])


def method_summaries(records: list[dict], grasp: str, names: list[str]) -> dict:
    """{method: error summary with its failure count and reasons} over `records`."""
    per_method = {}
    for name in names:
        failed = [r["failures"][(grasp, name)] for r in records if (grasp, name) in r["failures"]]
        reasons: dict[str, int] = {}
        for reason in failed:
            reasons[reason] = reasons.get(reason, 0) + 1
        per_method[name] = {**summarize(_errors(records, grasp, name)),
                            "failures": len(failed), "failure_reasons": reasons}
    return per_method


def view_angle_bins(records: list[dict], grasp: str, names: list[str]) -> list[dict]:
    """Per view-angle bin of the fronts (`FRONT_SETS`): its range, n and each method's error
    summary."""
    fronts = [r for r in records if r["set"] in FRONT_SETS]
    bins = []
    for lo, hi in zip(VIEW_ANGLE_BINS[:-1], VIEW_ANGLE_BINS[1:], strict=True):
        inside = [r for r in fronts if lo <= r["view_angle_deg"] < hi]
        bins.append({"lo_deg": lo, "hi_deg": hi, "n": len(inside),
                     "methods": {n: summarize(_errors(inside, grasp, n)) for n in names}})
    return bins


def analyse(records: list[dict], names: list[str], reference: str | None,
            protocol: Protocol | None = None) -> dict:
    """results.json content: the protocol that classified `records`, the main table per grasp
    (per method summaries and failures, pairwise tests of the reference against every other
    method, breakdowns by category and joint type), sample counts per set, each stress set's
    and all samples' summaries, and the errors of the fronts per view-angle bin."""
    main = [r for r in records if r["set"] == MAIN]
    counts = {s: sum(r["set"] == s for r in records) for s in (MAIN, *REASONS)}
    out = {"reference": reference, "protocol": asdict(protocol or Protocol()),
           "samples": {**counts, "total": len(records)}, "grasps": {}}
    for grasp in GRASPS:
        pairs = {}
        if reference in names:
            for name in names:
                if name == reference:
                    continue
                both = [r for r in main if (grasp, reference) in r["errors"]
                        and (grasp, name) in r["errors"]]
                pairs[f"{reference}_vs_{name}"] = paired_test(
                    np.array([r["errors"][(grasp, reference)] for r in both]),
                    np.array([r["errors"][(grasp, name)] for r in both]))
        breakdown = {}
        for key in ("category", "joint_type"):
            groups = sorted({r[key] for r in main})
            breakdown[key] = {
                g: {name: summarize(_errors(main, grasp, name, lambda r, g=g, key=key:
                                            r[key] == g)) for name in names}
                for g in groups
            }
        out["grasps"][grasp] = {"methods": method_summaries(main, grasp, names), "pairs": pairs,
                                "breakdown": breakdown}
    subsets = {reason: [r for r in records if r["set"] == reason] for reason in REASONS}
    subsets["all_samples"] = records
    out["stress_sets"] = {
        name: {"n": len(subset),
               "grasps": {g: {"methods": method_summaries(subset, g, names)} for g in GRASPS}}
        for name, subset in subsets.items()}
    out["view_angle"] = {"sets": list(FRONT_SETS),
                         "bins": view_angle_bins(records, "centroid", names)}
    if any(r.get("flow") for r in main):
        out["flow_diagnosis"] = {**{key: group_table(main, names, key)
                                    for key in ("category", "joint_type")},
                                 "large_errors": large_error_summary(main, names)}
    return out


def _cell(summary: dict) -> str:
    return f"{summary['mean_deg']:.2f} ± {summary['std_deg']:.2f}" if summary.get("n") else "–"


STRESS_TITLES = {
    "rack_or_tray": "racks and trays",
    "lever": "hinge-handle levers",
    "other_part": "other parts (not a GAPartNet front)",
    "too_few_points": "too few points",
    "no_visible_handle": "no visible handle",
    "grazing_or_back_view": "grazing or back view",
    "all_samples": "all samples",
}


def markdown_table(results: dict, names: list[str], skipped: dict[str, str]) -> str:
    """The paper's layout (mean ± std in degrees, best in bold) per grasp point on the main
    table, with n, failures and the breakdowns; then the stress sets and the view-angle bins."""
    counts, protocol = results["samples"], results["protocol"]
    lines = [f"Main table (the paper's protocol): {counts[MAIN]} of {counts['total']} "
             f"(view, movable part) samples: GAPartNet fronts ({', '.join(protocol['fronts'])}) "
             f"with at least {protocol['min_points']} points, a visible handle (at least "
             f"{protocol['min_handle_pixels']} pixels, paired by the perception rule) and a "
             f"view angle under {protocol['max_view_angle_deg']:g} deg. The rest are the "
             "stress sets below.", ""]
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
    lines += ["### Stress sets: the samples outside the main table, centroid grasp point (deg)",
              "", "| set | n | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    for name, stress in results["stress_sets"].items():
        per = stress["grasps"]["centroid"]["methods"]
        cells = [_cell(per[n]) + (f" (failed {per[n]['failures']})" if per[n]["failures"] else "")
                 for n in names]
        lines.append(f"| {STRESS_TITLES.get(name, name)} | {stress['n']} | " + " | ".join(cells)
                     + " |")
    lines += ["", "### Error against view angle: the fronts (main table, no visible handle, "
              "grazing or back view), centroid grasp point (deg)", "",
              "| view angle | n | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    for b in results["view_angle"]["bins"]:
        lines.append(f"| {b['lo_deg']:.0f}–{b['hi_deg']:.0f} | {b['n']} | "
                     + " | ".join(_cell(b["methods"][n]) for n in names) + " |")
    lines.append("")
    for name, reason in skipped.items():
        lines.append(f"- `{name}` did not run: {reason}")
    return "\n".join(lines) + "\n"


SAMPLE_COLUMNS = ("sample_id", "category", "joint_type", "semantic", "n_points", "points_crc",
                  "handle_pixels", "view_angle_deg", "set")


def per_sample_csv(records: list[dict], names: list[str]) -> str:
    """The protocol's attributes of each sample (`set`: main or its exclusion reason) and, per
    grasp and method, the error (deg) or the failure reason."""
    columns = [f"{g}:{n}" for g in GRASPS for n in names]
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow([*SAMPLE_COLUMNS, *columns])
    for r in records:
        row = []
        for g in GRASPS:
            for n in names:
                if (g, n) in r["errors"]:
                    row.append(f"{r['errors'][(g, n)]:.4f}")
                else:
                    row.append(f"failed: {r['failures'][(g, n)]}" if (g, n) in r["failures"]
                               else "")
        attributes = [f"{r[c]:.2f}" if c == "view_angle_deg" else r[c] for c in SAMPLE_COLUMNS]
        writer.writerow([*attributes, *row])
    return buf.getvalue()


def write_outputs(out_dir: Path, records: list[dict], results: dict, names: list[str],
                  skipped: dict[str, str]) -> dict[str, Path]:
    """results.json, per_sample.csv, table.md, one violin plot per grasp point (main table)
    and the error against view angle of the fronts."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"results": out_dir / "results.json", "per_sample": out_dir / "per_sample.csv",
             "table": out_dir / "table.md"}
    write_json_atomic(paths["results"], {**results, "skipped_methods": skipped})
    write_bytes_atomic(paths["per_sample"], per_sample_csv(records, names).encode())
    write_bytes_atomic(paths["table"], markdown_table(results, names, skipped).encode())
    reference = results["reference"]
    main = [r for r in records if r["set"] == MAIN]
    if "flow_diagnosis" in results:
        paths.update(write_flow_diagnosis(out_dir, main, names))
    for grasp in GRASPS:
        errors = {n: _errors(main, grasp, n) for n in names}
        p = {n: results["grasps"][grasp]["pairs"].get(f"{reference}_vs_{n}", {}).get("p_t")
             for n in names}
        name = "violin.png" if grasp == "centroid" else f"violin_{grasp}.png"
        paths[f"violin_{grasp}"] = violin_plot(errors, reference, p, out_dir / name,
                                               title=f"main table, grasp point: {grasp}")
    fronts = [r for r in records if r["set"] in FRONT_SETS]
    series = {n: (np.array([r["view_angle_deg"] for r in fronts
                            if ("centroid", n) in r["errors"]]),
                  _errors(fronts, "centroid", n)) for n in names}
    paths["view_angle"] = binned_error_plot(
        series, VIEW_ANGLE_BINS, out_dir / "error_vs_view_angle.png",
        xlabel="view angle: opening direction vs. direction to the camera (deg)",
        title="fronts, centroid grasp point")
    return paths


def write_flow_diagnosis(out_dir: Path, main: list[dict], names: list[str]) -> dict[str, Path]:
    """flow_diagnosis.md (medians by category and joint type), flow_per_sample.csv and
    flow_vs_error.png (each network method's direction error against its mean-flow angle) of
    the main table's samples."""
    paths = {"flow_diagnosis": out_dir / "flow_diagnosis.md",
             "flow_per_sample": out_dir / "flow_per_sample.csv"}
    write_bytes_atomic(paths["flow_diagnosis"], diagnosis_markdown(main, names).encode())
    rows = per_sample_rows(main, names)
    write_bytes_atomic(paths["flow_per_sample"], flow_per_sample_csv(rows).encode())
    series = {n: (np.array([r["mean_angle_deg"] for r in rows if r["method"] == n]),
                  np.array([r["error_deg"] for r in rows if r["method"] == n]))
              for n in names if any(r["method"] == n for r in rows)}
    paths["flow_vs_error"] = scatter_panels(
        series, out_dir / "flow_vs_error.png", "mean-flow angle to the true flow (deg)",
        "direction error, centroid (deg)", "main table: the net's flow against its estimate",
        diagonal=True)
    return paths


def open_split(manifest: Path, split: str | None, categories=None) -> ViewDataset:
    """The views of one split of a built dataset (of `categories` only, when given), with a
    clear error when there are none."""
    if not Path(manifest).exists():
        raise FileNotFoundError(f"no dataset manifest at {manifest}: build one with "
                                "vitacman-build (and set eval.dataset=.../manifest.json)")
    categories = None if categories is None else [str(c) for c in categories]
    dataset = ViewDataset(manifest, fields=FIELDS, split=split, categories=categories)
    if len(dataset) == 0:
        among = f" of categories {categories}" if categories is not None else ""
        raise ValueError(f"{manifest} has no {split!r} views{among}")
    return dataset


def metrics_for_logger(results: dict) -> dict[str, float]:
    """Flat scalars (main-table method means, medians, failures, pair p-values; sample counts
    per set) for a Lightning logger."""
    flat = {f"direction/samples/{name}": float(n) for name, n in results["samples"].items()}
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

    protocol = Protocol.from_config(OmegaConf.to_container(cfg.eval.protocol, resolve=True))
    methods, skipped = build_methods(OmegaConf.to_container(cfg.eval.methods, resolve=True))
    dataset = open_split(Path(cfg.eval.dataset), cfg.eval.split, cfg.eval.get("categories"))
    names = [m.name for m in methods]
    reference = cfg.eval.reference if cfg.eval.reference in names else None
    shard, num_shards = int(cfg.eval.get("shard", 0)), int(cfg.eval.get("num_shards", 1))
    views = shard_views(len(dataset), shard, num_shards)
    start = time.perf_counter()
    records, seconds = run_methods(dataset, methods, protocol, bool(cfg.eval.progress),
                                   bool(cfg.eval.get("diagnose_flow", False)),
                                   bool(cfg.eval.get("only_main", False)),
                                   cfg.eval.get("max_points"), int(cfg.seed), views)
    seconds["total"] = time.perf_counter() - start  # incl. reading views, protocol, diagnosis
    run = {"names": names, "reference": reference, "protocol": protocol, "skipped": skipped,
           "hparams": selected_params(list(cfg.eval.get("hparams_from") or [])),
           "shard": shard, "num_shards": num_shards}
    if num_shards > 1:  # the records, for the merge at the multirun's end (merge_shards)
        write_bytes_atomic(out_dir / SHARD_RECORDS, pickle.dumps({**run, "records": records,
                                                                  "seconds": seconds}))
    results, paths = write_run(out_dir, records, seconds, run)
    for logger in (instantiate(c) for c in (cfg.get("logger") or {}).values()):
        logger.log_metrics(metrics_for_logger(results))
        logger.save()
    counts = results["samples"]
    return ((out_dir / "table.md").read_text()
            + f"\nvitacman-eval: {len(records)} parts, {counts[MAIN]} in the main table; "
            + time_line(seconds) + f"; outputs in {out_dir}: "
            + ", ".join(p.name for p in paths.values()))


SHARD_RECORDS = "records.pkl"  # a shard's records (eval.num_shards > 1), merged at the end


def write_run(out_dir: Path, records: list[dict], seconds: dict, run: Mapping
              ) -> tuple[dict, dict[str, Path]]:
    """Analyse the records of a run (or of its merged shards) and write its outputs."""
    results = {**analyse(records, run["names"], run["reference"], run["protocol"]),
               "seconds": seconds, "parts": len(records), "hparams": run["hparams"],
               "shard": run["shard"], "num_shards": run["num_shards"]}
    return results, write_outputs(out_dir, records, results, run["names"], run["skipped"])


def merge_shards(folders: list[Path], out_dir: Path) -> dict[str, Path]:
    """The shards of direction runs (their records.pkl) merged into one run's outputs, one per
    label (`sweep_label`): in out_dir (one label) or out_dir/<label> (several); the same
    outputs as the run unsharded (shards are contiguous blocks of views). ValueError when a
    label's shards are not shards 0 .. n-1 of n. Returns {label: folder}."""
    groups: dict[str, list[dict]] = {}
    for folder in folders:
        groups.setdefault(sweep_label(folder), []).append(
            pickle.loads((Path(folder) / SHARD_RECORDS).read_bytes()))
    written = {}
    for label, shards in sorted(groups.items()):
        shards.sort(key=lambda part: part["shard"])
        n = shards[0]["num_shards"]
        if [part["shard"] for part in shards] != list(range(n)):
            raise ValueError(f"direction shards of {label or 'the sweep'}: got shards "
                             f"{[part['shard'] for part in shards]} of {n}; all of 0..{n - 1} "
                             "are needed")
        seconds = {name: {key: sum(part["seconds"][name][key] for part in shards)
                          for key in ("flow", "estimate")} for name in shards[0]["names"]}
        seconds["total"] = max(part["seconds"]["total"] for part in shards)  # side by side
        records = [r for part in shards for r in part["records"]]
        target = Path(out_dir) if len(groups) == 1 else Path(out_dir) / label.replace("/", "_")
        write_run(target, records, seconds, {**shards[0], "shard": None})
        written[label] = target
    return written


def time_line(seconds: dict) -> str:
    """Where a run's seconds went: network passes, estimators, the rest (views, protocol)."""
    flow = sum(s["flow"] for name, s in seconds.items() if name != "total")
    fits = sum(s["estimate"] for name, s in seconds.items() if name != "total")
    rest = seconds["total"] - flow - fits
    return (f"{seconds['total']:.0f} s: flows {flow:.0f} s, estimators {fits:.0f} s, "
            f"views and protocol {rest:.0f} s")
