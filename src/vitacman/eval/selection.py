"""Hyperparameters chosen on the validation views, applied once to the held-out categories.

A study is a Hydra multirun through the Optuna sweeper (`conf/hparams_search/`):
  vitacman-eval -m hparams_search=direction_estimator eval.dataset=... \
      eval.methods.vitacman.checkpoint=...
runs the direction benchmark on the training categories' `val` split, one trial per setting.
Each trial returns `objective_deg` of the searched method (`eval.objective`); the sweeper keeps
the winner in `<sweep dir>/optimization_results.yaml` and `StudySummary` writes `study.md` /
`study.json` (every trial: its parameters, its objective, every method's mean) beside it. A
later run takes the winner with `eval.hparams_from=[<optimization_results.yaml>, ...]`; a study
whose trials did not run on the `val` split is refused, so the test split is never tuned on.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from vitacman.data._atomic import write_json_atomic

#: the split a study must run on: the training categories' validation objects
STUDY_SPLIT = "val"
#: the only keys a study may set in the evaluated run
SELECTABLE_PREFIX = "eval.methods."


def objective_deg(results: dict, method: str, failure_deg: float = 90.0) -> float:
    """The main-table mean error (deg, centroid grasp) of `method`, each failure counted as
    `failure_deg` (90: the expected error of a random direction), so that a setting cannot win
    by failing on its hard samples."""
    methods = results["grasps"]["centroid"]["methods"]
    if method not in methods:
        raise ValueError(f"eval.objective={method}: not a method of this run "
                         f"(ran: {', '.join(methods) or 'none'})")
    summary = methods[method]
    n, failures = int(summary.get("n", 0)), int(summary["failures"])
    if n + failures == 0:
        raise ValueError(f"eval.objective={method}: the main table has no sample; the split "
                         f"has no movable front with a visible handle")
    return (summary.get("mean_deg", 0.0) * n + failure_deg * failures) / (n + failures)


def write_objective(cfg: DictConfig, out_dir: Path) -> float | None:
    """With `eval.objective` set: objective_deg of that method from the run's results.json,
    also written to objective.json; None without it."""
    method = cfg.eval.get("objective")
    if not method:
        return None
    failure_deg = float(cfg.eval.get("failure_deg", 90.0))
    value = objective_deg(json.loads((out_dir / "results.json").read_text()), str(method),
                          failure_deg)
    write_json_atomic(out_dir / "objective.json", {"method": str(method), "objective_deg": value,
                                                   "failure_deg": failure_deg})
    return value


def _study_split(results_file: Path) -> str:
    """The split the study's trials ran on (every trial's .hydra/config.yaml must agree)."""
    configs = sorted(results_file.parent.glob("*/.hydra/config.yaml"))
    if not configs:
        raise ValueError(f"eval.hparams_from: {results_file} has no trial folders beside it; "
                         f"give the optimization_results.yaml of a vitacman-eval study")
    splits = {str(OmegaConf.select(OmegaConf.load(c), "eval.split", default="")) for c in configs}
    return splits.pop() if len(splits) == 1 else "mixed"


def selected_params(files: Sequence[str | Path]) -> dict[str, object]:
    """{dotted key: value}: the best parameters of each study, checked (the file exists, the
    study ran on val, its keys are method settings, no key is chosen twice)."""
    chosen: dict[str, object] = {}
    for name in files:
        path = Path(name)
        if not path.is_file():
            raise FileNotFoundError(f"eval.hparams_from: no study result at {path} (run "
                                    f"vitacman-eval -m hparams_search=... first)")
        split = _study_split(path)
        if split != STUDY_SPLIT:
            raise ValueError(f"eval.hparams_from: {path} was chosen on the {split!r} split; "
                             f"hyperparameters are chosen on {STUDY_SPLIT!r} only")
        best = OmegaConf.to_container(OmegaConf.load(path)).get("best_params")
        if not isinstance(best, dict) or not best:
            raise ValueError(f"eval.hparams_from: {path} has no best_params")
        for key, value in best.items():
            if not key.startswith(SELECTABLE_PREFIX):
                raise ValueError(f"eval.hparams_from: {path} sets {key}; a study may set "
                                 f"{SELECTABLE_PREFIX}* only")
            if key in chosen and chosen[key] != value:
                raise ValueError(f"eval.hparams_from: {key} is chosen twice "
                                 f"({chosen[key]!r} and {value!r})")
            chosen[key] = value
    return chosen


def apply_selected(cfg: DictConfig) -> dict[str, object]:
    """Set `eval.hparams_from`'s chosen parameters in `cfg` (in place); the chosen dict."""
    chosen = selected_params(list(cfg.eval.get("hparams_from") or []))
    for key, value in chosen.items():
        if OmegaConf.select(cfg, key, default="<missing>") == "<missing>":
            raise ValueError(f"eval.hparams_from: {key} is not a key of this run's config")
        OmegaConf.update(cfg, key, value, merge=False)
    return chosen


def _searched_keys(sweep: Path, trials: list[dict[str, str]]) -> list[str]:
    """The study's parameters: those of hydra.sweeper.params and any override that varies."""
    hydra_files = sorted(sweep.glob("*/.hydra/hydra.yaml"))
    keys = []
    if hydra_files:
        params = OmegaConf.select(OmegaConf.load(hydra_files[0]), "hydra.sweeper.params") or {}
        keys = [str(k) for k in params]
    varying = {k for t in trials for k in t if len({u.get(k) for u in trials}) > 1}
    return keys + sorted(varying - set(keys))


def study_rows(sweep: Path) -> list[dict]:
    """One row per finished trial of a study folder: its number, the parameters it tried, its
    objective and every method's main-table mean."""
    found = sorted(sweep.glob("*/objective.json"), key=lambda p: int(p.parent.name))
    trials = [dict(str(o).split("=", 1) for o in
                   OmegaConf.load(f.parent / ".hydra" / "overrides.yaml")) for f in found]
    keys = _searched_keys(sweep, trials)
    rows = []
    for objective, overrides in zip(found, trials, strict=True):
        results = json.loads((objective.parent / "results.json").read_text())
        means = {name: s.get("mean_deg")
                 for name, s in results["grasps"]["centroid"]["methods"].items()}
        rows.append({"trial": int(objective.parent.name),
                     "params": {k: overrides[k] for k in keys if k in overrides},
                     **json.loads(objective.read_text()), "means_deg": means})
    return rows


def study_markdown(rows: list[dict], best: dict | None) -> str:
    """The study's table (one row per trial) and its winner."""
    methods = list(rows[0]["means_deg"])
    lines = ["Study on the val split (main table, centroid grasp; a failure counts "
             f"{rows[0]['failure_deg']:g} deg in the objective):", "",
             "| trial | setting | objective (deg) | " + " | ".join(methods) + " |",
             "|---|---|---:|" + "---:|" * len(methods)]
    for r in sorted(rows, key=lambda r: r["objective_deg"]):
        setting = ", ".join(f"{k.removeprefix(SELECTABLE_PREFIX)}={v}"
                            for k, v in r["params"].items())
        means = " | ".join("–" if v is None else f"{v:.2f}" for v in r["means_deg"].values())
        lines.append(f"| {r['trial']} | {setting} | {r['objective_deg']:.2f} | {means} |")
    if best:
        lines += ["", f"Chosen: {best['best_params']} (objective {best['best_value']:.2f} deg)."]
    return "\n".join(lines) + "\n"
