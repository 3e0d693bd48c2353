"""Paired comparison of two runs of one chain: a lever (the candidate) against its baseline.

`vitacman-eval eval=compare eval.baseline=A eval.candidate=B`: each run root holds
`seed<N>/<stage>/` folders, as `vitacman-demo` writes them (its `demo.root` is
`<root>/seed<N>`). `stage: direction` reads the held-out table's per_sample.csv; a
`select_<method>` stage reads its study's chosen trial (the lowest objective, the one the
direction stage takes). A run kept by `eval=keep` (its per_sample.csv files gzip-compressed)
is read the same way. Samples are paired by sample_id over the main table and kept only where
both runs scored the same points: equal `points_crc` (the fingerprint of the scored points);
runs written before that column (2026-12-18) are matched on `n_points` alone, which misses two
different subsamples of one view with as many part points. Every sample left out is counted
with its reason. A failed estimate counts `failure_deg`, as in the studies' objective. The seeds are
pooled (they draw different objects, so their samples are independent).
"""

from __future__ import annotations

import csv
import gzip
import json
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from vitacman.data._atomic import write_bytes_atomic, write_json_atomic
from vitacman.eval.stats import paired_test

PER_SAMPLE_NAMES = ("per_sample.csv", "per_sample.csv.gz")


def per_sample_file(folder: Path) -> Path | None:
    """A folder's per_sample.csv, or the per_sample.csv.gz `eval=keep` writes; None if neither
    (ValueError if both: which one was scored last is not known)."""
    found = [Path(folder) / n for n in PER_SAMPLE_NAMES if (Path(folder) / n).is_file()]
    if len(found) > 1:
        raise ValueError(f"{folder}: both per_sample.csv and per_sample.csv.gz; keep one")
    return found[0] if found else None


def stage_per_sample(root: Path, seed: int, stage: str) -> tuple[Path, dict]:
    """The per_sample file a stage scored, and the settings it scored with: the stage's own,
    or for a study (study.json) its chosen trial's and that trial's parameters."""
    folder = Path(root) / f"seed{seed}" / stage
    params = {}
    study = folder / "study.json"
    if study.is_file():
        trials = json.loads(study.read_text())["trials"]
        if not trials:
            raise ValueError(f"{study}: the study has no finished trial")
        best = min(trials, key=lambda t: t["objective_deg"])
        folder, params = folder / str(best["trial"]), dict(best["params"])
    found = per_sample_file(folder)
    if found is None:
        raise FileNotFoundError(f"{folder}: neither per_sample.csv nor study.json (not run, or "
                                f"not finished)")
    return found, params


def main_rows(per_sample_csv: Path) -> dict[str, dict]:
    """sample_id -> row of the main-table samples of a per_sample.csv (eval=direction's), or
    of its gzip-compressed form (a name ending in .gz)."""
    path = Path(per_sample_csv)
    with (gzip.open(path, "rt", newline="") if path.suffix == ".gz"
          else open(path, newline="")) as f:
        return {r["sample_id"]: r for r in csv.DictReader(f) if r["set"] == "main"}


def error_deg(value: str, failure_deg: float) -> float:
    """A per_sample.csv cell: the error (deg), or `failure_deg` for a failure ("failed: ...")."""
    if not value:
        raise ValueError("a main-table sample without an estimate for a compared method")
    return failure_deg if value.startswith("failed") else float(value)


def same_points(a: dict, b: dict) -> bool:
    """Whether two runs' rows of one sample were scored on the same points: their `points_crc`,
    or (a run without that column) their `n_points`."""
    if a.get("points_crc") and b.get("points_crc"):
        return a["points_crc"] == b["points_crc"]
    return a["n_points"] == b["n_points"]


def pair_samples(baseline: dict[str, dict], candidate: dict[str, dict],
                 categories: Sequence[str] | None) -> tuple[list[str], Counter]:
    """The sample ids both runs scored on the same points (sorted), and a count of the others
    by reason; samples of categories outside `categories` (None: all) are not counted."""
    wanted = set(categories) if categories else None
    keep, left_out = [], Counter()
    for key in sorted(set(baseline) | set(candidate)):
        row = baseline.get(key) or candidate[key]
        if wanted is not None and row["category"] not in wanted:
            continue
        if key not in candidate:
            left_out["only in the baseline"] += 1
        elif key not in baseline:
            left_out["only in the candidate"] += 1
        elif not same_points(baseline[key], candidate[key]):
            left_out["other points (another view or object)"] += 1
        else:
            keep.append(key)
    return keep, left_out


def _errors(rows: dict[str, dict], keys: list[str], column: str, failure_deg: float) -> np.ndarray:
    return np.array([error_deg(rows[k][column], failure_deg) for k in keys])


def compare_runs(baseline: Path, candidate: Path, seeds: Sequence[int], stage: str,
                 methods: Sequence[str], categories: Sequence[str] | None = None,
                 grasp: str = "centroid", failure_deg: float = 90.0
                 ) -> tuple[dict, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """Per seed and pooled over seeds, each method's mean error (deg) in both runs on the
    paired samples, per category, and one-sided paired tests both ways (`paired_test`); and
    per method the pooled paired errors (baseline (S,), candidate (S,))."""
    result = {"baseline": str(baseline), "candidate": str(candidate), "stage": stage,
              "grasp": grasp, "categories": list(categories) if categories else None,
              "failure_deg": failure_deg, "seeds": [], "pooled": {}}
    pooled = {m: ([], [], []) for m in methods}  # baseline errors, candidate errors, categories
    for seed in seeds:
        (b_file, b_params), (c_file, c_params) = (stage_per_sample(r, seed, stage)
                                                  for r in (baseline, candidate))
        b_rows, c_rows = main_rows(b_file), main_rows(c_file)
        keys, left_out = pair_samples(b_rows, c_rows, categories)
        if not keys:
            raise ValueError(f"seed {seed}: the two runs share no main-table sample")
        entry = {"seed": int(seed), "n": len(keys), "left_out": dict(left_out),
                 "params": {"baseline": b_params, "candidate": c_params}, "methods": {}}
        cats = [b_rows[k]["category"] for k in keys]
        for m in methods:
            column = f"{grasp}:{m}"
            if column not in b_rows[keys[0]] or column not in c_rows[keys[0]]:
                raise ValueError(f"seed {seed}: no column {column!r} in both runs' {stage}")
            x, y = (_errors(rows, keys, column, failure_deg) for rows in (b_rows, c_rows))
            pooled[m][0].extend(x)
            pooled[m][1].extend(y)
            pooled[m][2].extend(cats)
            entry["methods"][m] = _summary(x, y, cats)
        result["seeds"].append(entry)
    for m, (x, y, cats) in pooled.items():
        result["pooled"][m] = {**_summary(np.array(x), np.array(y), cats),
                               "better": paired_test(np.array(y), np.array(x)),
                               "worse": paired_test(np.array(x), np.array(y))}
    return result, {m: (np.array(x), np.array(y)) for m, (x, y, _) in pooled.items()}


def _summary(x: np.ndarray, y: np.ndarray, cats: Sequence[str]) -> dict:
    cats = np.asarray(cats)
    return {"n": int(x.size), "baseline_deg": float(x.mean()), "candidate_deg": float(y.mean()),
            "not_above": bool(y.mean() <= x.mean()),
            "by_category": {c: [float(x[cats == c].mean()), float(y[cats == c].mean())]
                            for c in sorted(set(cats))}}


def compare_markdown(result: dict) -> str:
    """compare.md: what was compared, per seed and pooled means, the tests, the left-out."""
    lines = [f"Baseline `{result['baseline']}` against candidate `{result['candidate']}`, "
             f"stage `{result['stage']}`, {result['grasp']} grasp point, main-table samples both "
             f"runs scored on the same points"
             + (f", categories {', '.join(result['categories'])}" if result["categories"] else "")
             + f"; a failure counts {result['failure_deg']:g} deg.", ""]
    lines += ["| seed | method | n | baseline (deg) | candidate (deg) | per category "
              "(baseline -> candidate) | settings (baseline -> candidate) |",
              "|---|---|---:|---:|---:|---|---|"]
    for entry in result["seeds"]:
        params = entry["params"]
        settings = (f"{_settings(params['baseline'])} -> {_settings(params['candidate'])}"
                    if params["baseline"] or params["candidate"] else "")
        for m, s in entry["methods"].items():
            lines.append(f"| {entry['seed']} | {m} | {s['n']} | {s['baseline_deg']:.2f} | "
                         f"{s['candidate_deg']:.2f} | {_by_category(s)} | {settings} |")
    lines += ["", "Pooled over the seeds (one-sided paired tests, each way):", "",
              "| method | n | baseline (deg) | candidate (deg) | mean diff (95% CI) | "
              "p better (t) | p worse (t) | p better (Wilcoxon) | candidate not above |",
              "|---|---:|---:|---:|---|---:|---:|---:|---|"]
    for m, s in result["pooled"].items():
        b = s["better"]
        lines.append(
            f"| {m} | {s['n']} | {s['baseline_deg']:.4f} | {s['candidate_deg']:.4f} | "
            f"{b['mean_diff_deg']:+.2f} ({b['ci_low_deg']:+.2f}, {b['ci_high_deg']:+.2f}) | "
            f"{b['p_t']:.2g} | {s['worse']['p_t']:.2g} | {b['p_wilcoxon']:.2g} | "
            f"{'yes' if s['not_above'] else 'no'} |")
    left = Counter()
    for entry in result["seeds"]:
        left.update(entry["left_out"])
    lines += ["", "Samples left out: " + ("; ".join(f"{n} {why}" for why, n in left.items())
                                         if left else "none") + "."]
    return "\n".join(lines) + "\n"


def _settings(params: dict) -> str:
    """A study's chosen parameters, each key shortened to its last two parts (estimator.k)."""
    return ", ".join(f"{'.'.join(k.split('.')[-2:])}={v}" for k, v in params.items()) or "-"


def _by_category(summary: dict) -> str:
    return ", ".join(f"{c} {a:.2f} -> {b:.2f}" for c, (a, b) in summary["by_category"].items())


def run_eval(cfg: DictConfig, out_dir: Path) -> str:
    """compare.json, compare.md and compare.png (candidate against baseline error, one panel
    per method, every paired sample) in `out_dir`; the markdown as the summary."""
    from vitacman.eval.plots import scatter_panels

    e = cfg.eval
    for key in ("baseline", "candidate"):
        if not e.get(key) or not Path(e[key]).is_dir():
            raise FileNotFoundError(f"eval.{key}={e.get(key)}: not a run folder (the parent of "
                                    f"its seed<N>/ folders)")
    result, pairs = compare_runs(Path(e.baseline), Path(e.candidate), [int(s) for s in e.seeds],
                          str(e.stage), [str(m) for m in e.methods],
                          OmegaConf.to_container(e.categories) if e.categories else None,
                          str(e.grasp), float(e.failure_deg))
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out_dir / "compare.json", result)
    text = compare_markdown(result)
    write_bytes_atomic(out_dir / "compare.md", text.encode())
    scatter_panels(pairs, out_dir / "compare.png", "baseline error (deg)",
                   "candidate error (deg)", title=f"{e.stage}: candidate against baseline",
                   diagonal=True)
    return text

