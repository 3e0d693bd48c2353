"""Console entry points. Thin: compose the config, call the library, report.

Each entry point is a `@hydra.main` over its own primary config in `conf/` (`assets.yaml`,
`build.yaml`, ...), so every option is a command-line override and `-m` runs sweeps.
"""

from __future__ import annotations

import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig

from vitacman.config import CONF_DIR, check_config_types

_MAIN = {"config_path": str(CONF_DIR), "version_base": "1.3"}


def _fail(entry_point: str, err: Exception) -> None:
    """Exit with status 1 and the error's message (bad input is not a crash: no traceback), on
    stderr and in the run's log file (Hydra's `<run dir>/<job>.log`)."""
    import logging

    message = f"{entry_point}: {err}"
    record = logging.LogRecord(entry_point, logging.ERROR, __file__, 0, message, None, None)
    for handler in logging.getLogger().handlers:
        if isinstance(handler, logging.FileHandler):
            handler.handle(record)
    print(message, file=sys.stderr)
    sys.exit(1)


def _check_types(entry_point: str, cfg: DictConfig) -> None:
    """Fail at once, in one line, on a value of the wrong type, given on the command line or set
    by an experiment file (`check_config_types`)."""
    try:
        check_config_types(cfg)
    except ValueError as err:
        _fail(entry_point, err)


@hydra.main(config_name="assets", **_MAIN)
def assets(cfg: DictConfig) -> None:
    """Generate procedural articulated objects / index PartNet-Mobility folders."""
    _check_types("vitacman-assets", cfg)
    from omegaconf import OmegaConf

    from vitacman.assets.catalog import build_catalog

    try:
        result = build_catalog(
            OmegaConf.to_container(cfg.assets, resolve=True),
            OmegaConf.to_container(cfg.split, resolve=True),
            int(cfg.seed),
        )
    except ValueError as err:  # AssetError included: bad config or object folders
        _fail("vitacman-assets", err)
    total = sum(sum(c.values()) for c in result.counts.values())
    print(f"vitacman-assets: {total} objects in {result.output_dir}")
    for category, counts in sorted(result.counts.items()):
        print(f"  {category}: " + ", ".join(f"{s} {n}" for s, n in sorted(counts.items())))
    if result.skipped:
        print(f"  skipped {len(result.skipped)} folders:")
        for reason in result.skipped:
            print(f"    {reason}")
    if result.notes:
        print(f"  {len(result.notes)} objects read with changes (one line each):")
        for note in result.notes:
            print(f"    {note}")
    print(f"index: {result.index_json} and {result.index_csv}")


@hydra.main(config_name="build", **_MAIN)
def build(cfg: DictConfig) -> None:
    """Render objects in SAPIEN into a sharded dataset."""
    _check_types("vitacman-build", cfg)
    from omegaconf import OmegaConf

    from vitacman.data.builder import format_report, run_build
    from vitacman.sim import RenderingUnavailable

    dataset = OmegaConf.to_container(cfg.dataset, resolve=True)
    render = OmegaConf.to_container(cfg.render, resolve=True)
    try:
        manifest = run_build(dataset, render, int(cfg.seed), cfg.shard, bool(cfg.progress),
                             config=OmegaConf.to_container(cfg, resolve=True))
    except (FileNotFoundError, ValueError, RenderingUnavailable) as err:
        _fail("vitacman-build", err)
    if manifest is None:
        print(f"vitacman-build: shard {cfg.shard} done; other shards still to build in "
              f"{dataset['root']}")
        return
    print(format_report(manifest))
    print(f"vitacman-build: dataset in {dataset['root']} (manifest.json, shards/, coco/)")


@hydra.main(config_name="train", **_MAIN)
def train(cfg: DictConfig) -> None:
    """Train the flow net, its ablation, FlowBot3D or the detector."""
    _check_types("vitacman-train", cfg)
    from vitacman.models.train import run_training

    try:
        result = run_training(cfg)
    except (FileNotFoundError, ValueError) as err:  # missing/empty dataset, format, checkpoint
        _fail("vitacman-train", err)
    if not result.is_global_zero:
        return
    score = ("" if result.best_score is None
             else f" ({cfg.checkpoint.monitor} {result.best_score:.4g})")
    print(f"vitacman-train: {cfg.model.name} trained; best checkpoint {result.best}{score}")
    print(f"  last (resume with ckpt_path=...): {result.last}")
    print(f"  weights: {result.weights}; config: {result.checkpoint_dir / 'config.yaml'}")
    metric = cfg.get("optimized_metric")  # a study's objective (hparams_search=flownet)
    if metric:
        if metric not in (result.metrics or {}):
            _fail("vitacman-train", ValueError(
                f"optimized_metric={metric} was not logged; logged: "
                f"{', '.join(sorted(result.metrics or {}))}"))
        return result.metrics[metric]
    return None


# eval=<name> -> the module whose `run_eval(cfg, out_dir) -> str` (a printable summary) runs it
EVALUATORS = {"direction": "vitacman.eval.direction",
              "detection": "vitacman.eval.detection",
              "rollout": "vitacman.eval.rollout",
              "compare": "vitacman.eval.compare",
              "keep": "vitacman.eval.keep"}


@hydra.main(config_name="eval", **_MAIN)
def evaluate(cfg: DictConfig) -> None:
    """Evaluate direction estimators, the detector or tactile rollouts."""
    _check_types("vitacman-eval", cfg)
    import importlib

    from hydra.core.hydra_config import HydraConfig

    if cfg.eval.name not in EVALUATORS:
        _fail("vitacman-eval", ValueError(f"unknown eval={cfg.eval.name}; "
                                          f"known: {', '.join(sorted(EVALUATORS))}"))
    from vitacman.eval.selection import apply_selected, write_objective

    module = importlib.import_module(EVALUATORS[cfg.eval.name])
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    try:
        for key, value in apply_selected(cfg).items():
            print(f"vitacman-eval: {key}={value} (chosen on val)")
        summary = module.run_eval(cfg, out_dir)
        objective = write_objective(cfg, out_dir)
    except (FileNotFoundError, ValueError) as err:  # missing dataset, checkpoint, bad config
        _fail("vitacman-eval", err)
    print(summary)
    return objective  # a study's trial value (hparams_search=...); None otherwise


@hydra.main(config_name="infer", **_MAIN)
def infer(cfg: DictConfig) -> None:
    """Run the vision pipeline on a real RGB-D capture."""
    _check_types("vitacman-infer", cfg)
    from hydra.core.hydra_config import HydraConfig

    from vitacman.perception.infer import format_summary, run_from_config

    out_dir = Path(HydraConfig.get().runtime.output_dir)
    # direction.* keys set on the command line win over a recipe's
    given = [o.split("=", 1)[0].lstrip("+~") for o in HydraConfig.get().overrides.task]
    keep = {k.removeprefix("direction.") for k in given if k.startswith("direction.")}
    try:
        result, paths = run_from_config(cfg, out_dir, keep)
    except (FileNotFoundError, ValueError) as err:  # CaptureError included: bad input files
        _fail("vitacman-infer", err)
    print(format_summary(result, paths))


@hydra.main(config_name="demo", **_MAIN)
def demo(cfg: DictConfig) -> None:
    """Run the whole pipeline on the built-in default and write a report."""
    _check_types("vitacman-demo", cfg)
    import shutil

    from hydra.core.hydra_config import HydraConfig

    from vitacman.demo import StageFailed, run_demo

    try:
        result = run_demo(cfg)
    except (StageFailed, ValueError) as err:
        _fail("vitacman-demo", err)
    job_dir = Path(HydraConfig.get().runtime.output_dir)
    scored = {r.name for r in result.records}  # not cut by demo.until
    # for the seeds' aggregate (-m seed=...): the held-out table's results into the job
    # folder, further direction tables' into <job>/<stage>/
    for stage, target in (("direction", job_dir), ("direction_extra", job_dir / "direction_extra")):
        source = result.root / stage
        if stage not in scored or target.resolve() == source.resolve():
            continue
        for name in ("results.json", "per_sample.csv"):
            if (source / name).is_file():
                target.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(source / name, target / name)
    reused = sum(r.reused for r in result.records)
    print(f"vitacman-demo: done in {result.seconds / 60:.1f} min ({reused} of "
          f"{len(result.records)} stages reused)")
    print(f"  report: {result.report_md}")
    print(f"          {result.report_html} (images inline)")
