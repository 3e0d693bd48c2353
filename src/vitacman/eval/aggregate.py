"""Aggregate a multirun's direction results over seeds: mean and spread of each method's mean.

Installed as a Hydra callback (conf/hydra/default.yaml): after `vitacman-eval -m seed=0,1,2`
it writes `aggregate.json` and `aggregate.md` into the sweep directory. A study (the Optuna
sweeper, `hparams_search=...`) gets `study.json` / `study.md` instead: its trials are settings,
not seeds (`vitacman.eval.selection`). Sweeps of other tasks have no results.json and are left
alone.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from vitacman.data._atomic import write_bytes_atomic, write_json_atomic


def aggregate_runs(result_files: list[Path]) -> dict:
    """{grasp: {method: {runs, mean_of_means, std_of_means, min, max}}} over results.json files."""
    per: dict[str, dict[str, list[float]]] = {}
    for path in result_files:
        results = json.loads(Path(path).read_text())
        for grasp, res in results["grasps"].items():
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


def aggregate_markdown(agg: dict) -> str:
    lines = []
    for grasp, methods in agg.items():
        lines += [f"### Mean direction error over runs, {grasp} grasp point (deg)", "",
                  "| method | runs | mean of means ± std | min | max |", "|---|---|---|---|---|"]
        for name, a in methods.items():
            lines.append(f"| {name} | {a['runs']} | {a['mean_of_means']:.2f} ± "
                         f"{a['std_of_means']:.2f} | {a['min']:.2f} | {a['max']:.2f} |")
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
    """Hydra callback: aggregate every job's results.json at the end of a multirun."""

    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        sweep = Path(config.hydra.sweep.dir)
        files = sorted(sweep.glob("*/results.json"))
        if not files:
            return
        if "optuna" in str(config.hydra.sweeper.get("_target_", "")):
            write_study(sweep)
            return
        agg = aggregate_runs(files)
        write_json_atomic(sweep / "aggregate.json", agg)
        write_bytes_atomic(sweep / "aggregate.md", aggregate_markdown(agg).encode())
        print(f"aggregated {len(files)} runs into {sweep / 'aggregate.md'}")
