"""Aggregate a multirun's direction results over seeds: mean and spread of each method's mean.

Installed as a Hydra callback (conf/hydra/default.yaml): after `vitacman-eval -m seed=0,1,2`
(or `vitacman-demo -m ... seed=0,1,2`, whose jobs copy their direction stage's results.json and
per_sample.csv into their job folders) it writes `aggregate.json` and `aggregate.md` into the
sweep directory: each method's mean over runs, and paired tests over all runs' samples. A
study (the Optuna sweeper, `hparams_search=...`) gets `study.json` / `study.md` instead: its
trials are settings, not seeds (`vitacman.eval.selection`). Sweeps of other tasks have no
results.json and are left alone.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from vitacman.data._atomic import write_bytes_atomic, write_json_atomic


def aggregate_runs(result_files: list[Path], stress_set: str | None = None) -> dict:
    """{grasp: {method: {runs, mean_of_means, std_of_means, min, max}}} over results.json files,
    of their main table (or of one stress set's table)."""
    per: dict[str, dict[str, list[float]]] = {}
    for path in result_files:
        results = json.loads(Path(path).read_text())
        grasps = (results["grasps"] if stress_set is None
                  else results["stress_sets"].get(stress_set, {}).get("grasps", {}))
        for grasp, res in grasps.items():
            for name, summary in res["methods"].items():
                if summary.get("n"):
                    per.setdefault(grasp, {}).setdefault(name, []).append(summary["mean_deg"])
    return {
        grasp: {
            name: {"runs": len(v), "mean_of_means": float(np.mean(v)),
                   "std_of_means": float(np.std(v, ddof=1)) if len(v) > 1 else 0.0,
                   "min": float(np.min(v)), "max": float(np.max(v))}
            for name, v in methods.items()
        }
        for grasp, methods in per.items()
    }


def pooled_pairs(per_sample_files: list[Path], reference: str, grasp: str = "centroid"
                 ) -> dict[str, dict]:
    """One-sided paired tests of `reference` against every other method over the main-table
    samples of all runs together (seeds draw different objects: the samples are independent),
    from their per_sample.csv files; pairs where both methods gave a direction."""
    from vitacman.eval.compare import main_rows

    rows = [r for path in per_sample_files for r in main_rows(path).values()]
    if not rows:
        return {}
    prefix = f"{grasp}:"
    methods = [c.removeprefix(prefix) for c in rows[0] if c.startswith(prefix)]
    if reference not in methods:
        return {}
    # here, not at the top: every entry point loads this module as its Hydra callback, and
    # scipy.stats costs a second and a half of start-up to those that never aggregate
    from vitacman.eval.stats import paired_test

    def number(text: str) -> float | None:
        try:
            return float(text)
        except ValueError:
            return None  # "failed: ..." or empty

    out = {}
    for name in methods:
        if name == reference:
            continue
        pairs = [(number(r[prefix + reference]), number(r[prefix + name])) for r in rows]
        pairs = [(a, b) for a, b in pairs if a is not None and b is not None]
        ours, theirs = np.array(pairs).reshape(-1, 2).T
        out[f"{reference}_vs_{name}"] = paired_test(ours, theirs)
    return out


def aggregate_markdown(agg: dict) -> str:
    lines = []
    pooled = agg.get("pooled_pairs")
    for grasp, methods in agg.items():
        if grasp == "pooled_pairs":
            continue
        lines += [f"### Mean direction error over runs, {grasp} grasp point (deg)", "",
                  "| method | runs | mean of means ± std | min | max |", "|---|---|---|---|---|"]
        for name, a in methods.items():
            lines.append(f"| {name} | {a['runs']} | {a['mean_of_means']:.2f} ± "
                         f"{a['std_of_means']:.2f} | {a['min']:.2f} | {a['max']:.2f} |")
        lines.append("")
    if pooled:
        lines += ["### Paired tests over every run's main-table samples together, centroid "
                  "grasp point (one-sided)", "",
                  "| pair | n | mean diff (deg) | p (t) | p (Wilcoxon) |", "|---|---|---|---|---|"]
        for pair, test in pooled.items():
            if test["p_t"] is None:
                lines.append(f"| {pair} | {test['n']} | – | – | – |")
                continue
            lines.append(f"| {pair} | {test['n']} | {test['mean_diff_deg']:.2f} | "
                         f"{test['p_t']:.2g} | {test['p_wilcoxon']:.2g} |")
        lines.append("")
    return "\n".join(lines)


def write_study(sweep: Path) -> None:
    """study.json / study.md of an Optuna study's sweep folder."""
    from omegaconf import OmegaConf

    from vitacman.eval.selection import study_markdown, study_rows

    rows = study_rows(sweep)
    if not rows:
        return
    best_file = sweep / "optimization_results.yaml"
    best = OmegaConf.to_container(OmegaConf.load(best_file)) if best_file.is_file() else None
    write_json_atomic(sweep / "study.json", {"trials": rows, "best": best})
    write_bytes_atomic(sweep / "study.md", study_markdown(rows, best).encode())
    print(f"study of {len(rows)} trials in {sweep / 'study.md'}")


class AggregateSeeds(Callback):
    """Hydra callback at the end of a multirun: an Optuna study's study.md; direction or
    rollout shards merged into one table (vitacman.eval.direction.merge_shards,
    vitacman.eval.rollout.merge_runs); else every job's results.json aggregated over seeds."""

    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        sweep = Path(config.hydra.sweep.dir)
        files = sorted(sweep.glob("*/results.json"))
        if not files:
            return
        if "optuna" in str(config.hydra.sweeper.get("_target_", "")):
            write_study(sweep)
            return
        if all((f.parent / "records.pkl").is_file() for f in files):  # direction shards
            from vitacman.eval.direction import merge_shards

            for label, out in merge_shards([f.parent for f in files], sweep).items():
                print(f"merged the direction shards of {label or 'the sweep'} into {out}")
            return
        if all("rollouts" in json.loads(f.read_text()) for f in files):
            from vitacman.eval.rollout import merge_runs

            for label, out in merge_runs([f.parent for f in files], sweep).items():
                print(f"merged the rollout shards of {label or 'the sweep'} into {out}")
            return
        write_aggregate(files, sweep, "aggregate")
        # vitacman-demo's further direction tables (e.g. direction_extra), copied by its jobs
        # into <job>/<stage>/: an aggregate of their own, main table and stress sets
        for stage in sorted({f.parent.name for f in sweep.glob("*/*/results.json")}):
            write_aggregate(sorted(sweep.glob(f"*/{stage}/results.json")), sweep,
                            f"aggregate_{stage}", stress_sets=True)


def write_aggregate(files: list[Path], out_dir: Path, stem: str, stress_sets: bool = False
                    ) -> None:
    """`<stem>.json` / `<stem>.md` in `out_dir`: the runs' main table over seeds with pooled
    paired tests (where every run has its per_sample.csv) and, with `stress_sets`, the table
    of every stress set that has samples."""
    agg = aggregate_runs(files)
    reference = json.loads(files[0].read_text()).get("reference")
    csvs = [f.parent / "per_sample.csv" for f in files if (f.parent / "per_sample.csv").is_file()]
    if reference and len(csvs) == len(files):
        agg["pooled_pairs"] = pooled_pairs(csvs, reference)
    text = aggregate_markdown(agg)
    if stress_sets:
        names = json.loads(files[0].read_text()).get("stress_sets", {})
        sets = {name: aggregate_runs(files, name) for name in names}
        agg = {"main": agg, "stress_sets": {k: v for k, v in sets.items() if v}}
        text = "\n".join([f"## Main table\n\n{text}"] + [
            f"## Stress set {name}\n\n{aggregate_markdown(table)}"
            for name, table in agg["stress_sets"].items()])
    write_json_atomic(out_dir / f"{stem}.json", agg)
    write_bytes_atomic(out_dir / f"{stem}.md", text.encode())
    print(f"aggregated {len(files)} runs into {out_dir / f'{stem}.md'}")
