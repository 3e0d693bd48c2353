"""`vitacman-demo`: the whole of Vi-TacMan on procedural objects, stage after stage, one report.

Stages (folders under `demo.root`, each a cached `Stage`):
  assets                 procedural objects of the eight categories (paper split by category),
                         or real PartNet-Mobility objects (`demo.assets.source`)
  detector_dataset,      where `demo.detector.enabled`: the detector's own views of the
  train_detector,        objects (and procedural ones: `demo.detector.data`), its training
  detection_val,         and its COCO mAP on the val split and the held-out split (before
  detection              the flow stages: `demo.until=detection` runs the detector alone)
  dataset                rendered views (training categories train/val, held-out test)
  procedural_assets,     where `demo.train.data` is procedural or both: procedural objects
  procedural_dataset     (`demo.procedural`) rendered for the trainings only
  train_<model>          the flow net, the no-normal ablation and FlowBot3D (CSV-logged);
                         with `demo.train.nets` > 1 also train_<model>_<i>, more nets of each
                         (their own training seeds), whose flows each method averages
  select_<method>        the method's estimator settings chosen on the val split (an Optuna
                         study, conf/hparams_search/); applied to the stages below
  direction_val          where `demo.direction_val.enabled`: the direction table on the val
                         split with those settings, to decide a lever (a method variant, say)
                         on val before the held-out split is scored: `demo.until=direction_val`
  direction              the direction table on the held-out categories: five methods,
                         paired one-sided tests, violin plot
  direction_extra        where `demo.direction_extra.categories` is set: the same on those
                         (extra, test-only) categories, a table of their own
  rollout                tactile rollouts from each method's direction, Tac-Man and open loop
                         (`demo.rollout.name`; `shards` > 1: a multirun of shards merged into
                         one table; `variants`: more such stages, e.g. gravity off; `partnet`:
                         the PartNet-Mobility objects rolled out too; `end_to_end`: each part
                         again from the trained detector's masks)
  partnet_*              where `demo.partnet.dir` holds PartNet-Mobility objects: their index,
                         their rendered views and the direction table of the same nets on them
then `report.md` / `report.html` in `demo.root`.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from vitacman.demo.stages import Stage, StageRecord, run_stage

# trained model -> the direction method that uses it (conf/method/<method>.yaml)
METHOD_OF_MODEL = {"flownet": "vitacman", "flownet_no_normal": "no_normal",
                   "flowbot3d": "flowbot3d"}
# demo.train.nets > 1: net i of a model trains with seed `seed + ENSEMBLE_SEED_STEP * i`
ENSEMBLE_SEED_STEP = 1000
# the thread counts of a stage's process when stages run side by side (demo.jobs > 1)
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS")


def _listed(values) -> list[str]:
    return [str(v) for v in (values or [])]


def demo_stages(demo: Mapping, seed: int) -> list[Stage]:
    """The stage list of a `demo` config node (plain dict), in running order."""
    root = Path(demo["root"])
    index = root / "assets" / "index.json"
    dataset = root / "dataset"
    stages = [
        assets_stage(demo["assets"], seed, root),
        *detector_stages(demo.get("detector") or {}, seed, root),
        Stage("dataset", "build",
              (f"seed={seed}", f"assets.index={index}", f"dataset.root={dataset}",
               *_listed(demo["dataset"]["overrides"])),
              ("manifest.json",), after=("assets",), title="Rendered dataset"),
    ]
    train_data, train_after = training_data(demo, seed, root, stages)
    checkpoints, trained_for = {}, {}  # method -> its checkpoint(s), its training stages
    for model in demo["train"]["models"]:
        if model not in METHOD_OF_MODEL:
            raise ValueError(f"demo.train.models: unknown model {model!r}; "
                             f"known {sorted(METHOD_OF_MODEL)}")
        nets = demo["train"].get("nets", 1)  # one count for every model, or {model: count}
        nets = int(nets.get(model, 1) if isinstance(nets, Mapping) else nets)
        if nets < 1:
            raise ValueError(f"demo.train.nets must be at least 1, got {nets} for {model}")
        paths = []
        for net in range(nets):  # net i > 0: its own training seed, its own stage
            name = f"train_{model}" + (f"_{net}" if net else "")
            stages.append(Stage(
                name, "train",
                (f"seed={seed + ENSEMBLE_SEED_STEP * net}",
                 f"experiment={demo['train']['experiment']}", f"model={model}",
                 *train_data,
                 f"datamodule.num_points={demo['train']['num_points']}", "logger=csv",
                 *_listed(demo["train"]["overrides"]),
                 *_listed((demo["train"].get("model_overrides") or {}).get(model, []))),
                ("checkpoints/best.ckpt",), after=train_after,
                title=f"Training: {model}" + (f", net {net + 1} of {nets}" if nets > 1 else "")))
            paths.append(root / name / "checkpoints" / "best.ckpt")
        checkpoints[METHOD_OF_MODEL[model]] = (str(paths[0]) if nets == 1
                                               else "[" + ",".join(map(str, paths)) + "]")
        trained_for[METHOD_OF_MODEL[model]] = tuple(p.parent.parent.name for p in paths)
    trained = tuple(s.name for s in stages if s.entry_point == "train")
    overrides_of = {method: [f"eval.methods.{method}.checkpoint={ckpt}",
                             f"eval.methods.{method}.num_points={demo['train']['num_points']}",
                             f"eval.methods.{method}.passes={demo['train'].get('passes', 1)}"]
                    for method, ckpt in checkpoints.items()}
    method_overrides = [o for overrides in overrides_of.values() for o in overrides]
    studies = []
    for method, search in (demo.get("select") or {}).get("searches", {}).items():
        if method not in checkpoints:
            raise ValueError(f"demo.select.searches: {method} has no trained model "
                             f"(demo.train.models gives {sorted(checkpoints)})")
        name = f"select_{method}"
        stages.append(Stage(
            name, "eval",
            (f"seed={seed}", f"hparams_search={search}",
             f"eval.dataset={dataset / 'manifest.json'}", *overrides_of[method],
             *_listed(demo["select"]["overrides"])),
            # its own net(s) only: a study starts as soon as they are trained, beside the
            # other trainings
            ("optimization_results.yaml", "study.md"), after=("dataset", *trained_for[method]),
            title=f"Estimator settings of {method}, chosen on val", multirun=True))
        studies.append(name)
    winners = ",".join(str(root / name / "optimization_results.yaml") for name in studies)
    chosen = [f"eval.hparams_from=[{winners}]"] if studies else []
    on_val = demo.get("direction_val") or {}
    if on_val.get("enabled"):
        stages.append(Stage(
            "direction_val", "eval",
            (f"seed={seed}", "eval=direction", "eval.split=val",
             f"eval.dataset={dataset / 'manifest.json'}", *method_overrides, *chosen,
             *_listed(on_val.get("overrides"))),
            ("results.json", "table.md", "violin.png"), after=("dataset", *trained, *studies),
            title="Direction estimation on the val split (the training categories)"))
    shards = int(demo["direction"].get("shards") or 1)  # the held-out table's shards
    stages.append(Stage(
        "direction", "eval",
        (f"seed={seed}", "eval=direction", f"eval.dataset={dataset / 'manifest.json'}",
         *method_overrides, *chosen, *_listed(demo["direction"]["overrides"]),
         *shard_overrides(shards)),
        ("results.json", "table.md", "violin.png"), after=("dataset", *trained, *studies),
        title="Direction estimation on held-out categories", multirun=shards > 1))
    extra = demo.get("direction_extra") or {}
    if extra.get("categories"):  # categories outside the paper's eight: their own table
        stages.append(Stage(
            "direction_extra", "eval",
            (f"seed={seed}", "eval=direction", f"eval.dataset={dataset / 'manifest.json'}",
             f"eval.categories=[{','.join(map(str, extra['categories']))}]",
             *method_overrides, *chosen, *_listed(extra.get("overrides"))),
            ("results.json", "table.md", "violin.png"),
            after=("dataset", *trained, *studies),
            title="Direction estimation on the extra categories ("
                  + ", ".join(map(str, extra["categories"])) + ")"))
    perceived, detected = end_to_end(demo, root)
    stages += rollout_stages(demo["rollout"], seed, index, "test",
                             [*method_overrides, *chosen, *perceived],
                             ("assets", *trained, *studies, *detected))
    return stages + partnet_stages(demo, seed, [*method_overrides, *chosen],
                                   (*trained, *studies))


def training_data(demo: Mapping, seed: int, root: Path, stages: list[Stage]
                  ) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The trainings' dataset overrides and the stages they wait for, by `demo.train.data`:
    `own` (the chain's dataset), `procedural` (only the procedural objects of
    `demo.procedural`, rendered in stages procedural_assets and procedural_dataset, appended to
    `stages`) or `both` (the chain's dataset and those together). Selection and scoring stay on
    the chain's own dataset."""
    data = demo["train"].get("data", "own")
    if data not in DATA_CHOICES:
        raise ValueError(f"demo.train.data must be own, procedural or both, got {data!r}")
    if data == "own":
        return (f"datamodule.dataset={root / 'dataset'}",), ("dataset",)
    more, rendered = procedural_stages(demo["procedural"], seed, root, "procedural_",
                                       "the trainings")
    stages += more
    return data_overrides(data, root / "dataset", rendered)


#: where a chain's nets or detector train: its own views, procedural ones, or both
DATA_CHOICES = ("own", "procedural", "both")


def procedural_stages(procedural: Mapping, seed: int, root: Path, prefix: str, purpose: str
                      ) -> tuple[list[Stage], Path]:
    """`<prefix>assets` (`procedural.per_category` procedural objects of each category) and
    `<prefix>dataset` (their views) for `purpose`; and that dataset's root."""
    assets, rendered = root / f"{prefix}assets", root / f"{prefix}dataset"
    return [
        Stage(f"{prefix}assets", "assets",
              (f"seed={seed}", f"assets.per_category={procedural['per_category']}",
               f"assets.output_dir={assets}", *_listed(procedural.get("overrides"))),
              ("index.json",), title=f"Procedural objects for {purpose}"),
        Stage(f"{prefix}dataset", "build",
              (f"seed={seed}", f"assets.index={assets / 'index.json'}",
               f"dataset.root={rendered}", *_listed(procedural.get("dataset_overrides"))),
              ("manifest.json",), after=(f"{prefix}assets",),
              title=f"Rendered procedural dataset for {purpose}"),
    ], rendered


def data_overrides(data: str, own: Path, rendered: Path) -> tuple[tuple[str, ...],
                                                                  tuple[str, ...]]:
    """A training's datamodule overrides and the stages it waits for (those named as the
    folders), on `rendered` (procedural) or on `own` with `rendered` joined (both)."""
    if data == "procedural":
        return (f"datamodule.dataset={rendered}",), (rendered.name,)
    return ((f"datamodule.dataset={own}", f"datamodule.more_datasets=[{rendered}]"),
            (own.name, rendered.name))


def detector_stages(detector: Mapping, seed: int, root: Path) -> list[Stage]:
    """`demo.detector` (none where `enabled` is false): the detector's own views of the chain's
    objects (`detector_dataset`), its training (`train_detector`, on those views, on the
    procedural objects of `detector.procedural` rendered in `detector_procedural_*`, or on
    both: `detector.data`) and its COCO mAP on the val split of `detector_dataset`
    (`detection_val`, where levers are decided) and on its held-out split (`detection`)."""
    if not detector.get("enabled"):
        return []
    data = detector.get("data", "own")
    if data not in DATA_CHOICES:
        raise ValueError(f"demo.detector.data must be own, procedural or both, got {data!r}")
    own = root / "detector_dataset"
    stages = [Stage("detector_dataset", "build",
                    (f"seed={seed}", f"assets.index={root / 'assets' / 'index.json'}",
                     f"dataset.root={own}", *_listed(detector.get("dataset_overrides"))),
                    ("manifest.json",), after=("assets",), title="Rendered views for the detector")]
    if data == "own":
        train, after = (f"datamodule.dataset={own}",), ("detector_dataset",)
    else:
        more, rendered = procedural_stages(detector["procedural"], seed, root,
                                           "detector_procedural_", "the detector")
        stages += more
        train, after = data_overrides(data, own, rendered)
    stages.append(Stage("train_detector", "train",
                        (f"seed={seed}", f"experiment={detector['experiment']}", *train,
                         "logger=csv", *_listed(detector.get("overrides"))),
                        ("checkpoints/best.ckpt",), after=after,
                        title="Training: the part detector"))
    for name, split, overrides, title in (
            ("detection_val", "val", "val_overrides", "the val split (COCO mAP: the decisions' "
                                                      "split)"),
            ("detection", "test", "eval_overrides", "the held-out categories (COCO mAP)")):
        stages.append(Stage(name, "eval",
                            (f"seed={seed}", "eval=detection",
                             f"eval.checkpoint={detector_checkpoint(root)}",
                             f"eval.dataset={own}", f"eval.split={split}",
                             *_listed(detector.get(overrides))),
                            ("results.json", "table.md"),
                            after=("detector_dataset", "train_detector"),
                            title=f"Part detection on {title}"))
    return stages


def detector_checkpoint(root: Path) -> Path:
    """The checkpoint the chain's `train_detector` stage keeps (its best val mAP)."""
    return root / "train_detector" / "checkpoints" / "best.ckpt"


def end_to_end(demo: Mapping, root: Path) -> tuple[list[str], tuple[str, ...]]:
    """The rollout stages' end-to-end overrides (`demo.rollout.end_to_end`: the parts again from
    the trained detector's masks, `vitacman.eval.perceived`) and the stage they wait for."""
    if not (demo.get("rollout") or {}).get("end_to_end"):
        return [], ()
    if not (demo.get("detector") or {}).get("enabled"):
        raise ValueError("demo.rollout.end_to_end needs the chain's detector: demo.detector."
                         "enabled=true")
    return (["eval.perception.enabled=true",
             f"eval.perception.detector.checkpoint={detector_checkpoint(root)}"],
            ("train_detector",))


def assets_stage(assets: Mapping, seed: int, root: Path) -> Stage:
    """`demo.assets`: procedural objects (`per_category` of each category), or with
    `source: partnet_mobility` the real objects of `partnet_dir` indexed in place."""
    source = assets.get("source", "procedural")
    if source == "procedural":
        chosen = (f"assets.per_category={assets['per_category']}",)
        title = "Procedural objects"
    elif source == "partnet_mobility":
        chosen = ("assets.source=partnet_mobility", f"assets.partnet_dir={assets['partnet_dir']}")
        title = "PartNet-Mobility objects"
    else:
        raise ValueError(f"demo.assets.source must be procedural or partnet_mobility, got "
                         f"{source!r}")
    return Stage("assets", "assets",
                 (f"seed={seed}", *chosen, f"assets.output_dir={root / 'assets'}",
                  *_listed(assets.get("overrides"))),
                 ("index.json",), title=title)


def shard_overrides(shards: int) -> list[str]:
    """A stage as a multirun of `shards` shards side by side (joblib, one process each),
    merged into one table at its end; none for one shard."""
    return ([f"eval.shard=range({shards})", f"eval.num_shards={shards}",
             "hydra/launcher=joblib", f"hydra.launcher.n_jobs={shards}"] if shards > 1 else [])


def rollout_stages(rollout: Mapping, seed: int, index: Path, split: str,
                   method_overrides: Sequence[str], after: Sequence[str],
                   prefix: str = "") -> list[Stage]:
    """The rollout stage `rollout.name` (`demo.rollout`; none where `enabled` is false) and one
    per `rollout.variants` entry
    (`<name>_<variant>`, its overrides added), on `split` of `index`; with `shards` > 1 each
    is a multirun of that many shards (joblib, one process per shard) merged into one table."""
    if not rollout.get("enabled", True):
        return []
    shards = int(rollout.get("shards") or 1)
    variants = {"": [], **{f"_{k}": v for k, v in (rollout.get("variants") or {}).items()}}
    stages = []
    for suffix, extra in variants.items():
        sharding = shard_overrides(shards)
        stages.append(Stage(
            f"{prefix}{rollout.get('name', 'rollout')}{suffix}", "eval",
            (f"seed={seed}", "eval=rollout", f"eval.assets_index={index}",
             f"eval.split={split}", *method_overrides, *_listed(rollout["overrides"]),
             *_listed(extra), *sharding),
            ("results.json", "table.md"), after=tuple(after),
            title=f"Tactile rollouts{' (' + suffix[1:] + ')' if suffix else ''}"
                  f"{' on PartNet-Mobility objects' if prefix else ''}",
            multirun=shards > 1))
    return stages


def rollout_stage_names(stages: Sequence[Stage]) -> list[str]:
    """The rollout stages of a stage list (their entry point reads eval=rollout)."""
    return [s.name for s in stages if "eval=rollout" in s.overrides]


def partnet_stages(demo: Mapping, seed: int, method_overrides: Sequence[str],
                   after: Sequence[str]) -> list[Stage]:
    """The real objects of `demo.partnet.dir` (when it is a folder): index, views, and the
    direction table on all of their views (their categories may be training ones: the nets
    never saw these objects)."""
    partnet = demo.get("partnet") or {}
    folder = partnet.get("dir")
    if not folder or not Path(folder).is_dir():
        return []
    root = Path(demo["root"])
    partnet_index = root / "partnet_assets" / "index.json"
    rollouts = (rollout_stages({**demo["rollout"], "shards": 1, "variants": {}},
                               seed, partnet_index, "null", method_overrides,
                               ("partnet_assets", *after), prefix="partnet_")
                if demo["rollout"].get("partnet") else [])
    return [
        Stage("partnet_assets", "assets",
              (f"seed={seed}", "assets.source=partnet_mobility", f"assets.partnet_dir={folder}",
               f"assets.output_dir={root / 'partnet_assets'}"),
              ("index.json",), title="PartNet-Mobility objects"),
        Stage("partnet_dataset", "build",
              (f"seed={seed}", f"assets.index={root / 'partnet_assets' / 'index.json'}",
               f"dataset.root={root / 'partnet_dataset'}",
               *_listed(partnet.get("dataset_overrides"))),
              ("manifest.json",), after=("partnet_assets",), title="PartNet-Mobility views"),
        Stage("partnet_direction", "eval",
              (f"seed={seed}", "eval=direction", "eval.split=null",
               f"eval.dataset={root / 'partnet_dataset' / 'manifest.json'}", *method_overrides,
               *_listed(partnet.get("overrides"))),
              ("results.json", "table.md"), after=("partnet_dataset", *after),
              title="Direction estimation on PartNet-Mobility objects"),
        *rollouts,
    ]


@dataclass
class DemoResult:
    root: Path
    records: list[StageRecord]
    report_md: Path
    report_html: Path
    seconds: float


def run_concurrently(stages: Sequence[Stage], root: Path, jobs: int, force: bool, log,
                     quiet: bool) -> list[StageRecord]:
    """Run the chain with up to `jobs` stages at once: a stage starts, in chain order, once
    every stage it reads (`after`) has finished. Each stage's process gets cores / jobs
    threads (OMP_NUM_THREADS, unless set), so concurrent stages do not oversubscribe the
    cores; a stage computes what it computes alone (the trainings run on one thread anyway).
    The first failure stops new starts; the running stages finish, then it is raised."""
    from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait

    names = {s.name for s in stages}
    keys: dict[str, str] = {}
    records: dict[str, StageRecord] = {}
    waiting, running, failure = list(stages), {}, None
    threads = str(max(1, (os.cpu_count() or 1) // jobs))
    saved = {v: os.environ.get(v) for v in THREAD_VARIABLES}
    for variable in THREAD_VARIABLES:
        os.environ.setdefault(variable, threads)
    try:
        with ThreadPoolExecutor(jobs) as pool:
            while (waiting and failure is None) or running:
                for stage in list(waiting):
                    if failure is not None or len(running) >= jobs:
                        break
                    if all(a in keys for a in stage.after if a in names):
                        waiting.remove(stage)
                        log(f"[{len(stages) - len(waiting)}/{len(stages)}] "
                            f"{stage.title or stage.name}")
                        running[pool.submit(run_stage, stage, root, dict(keys), force, log,
                                            quiet)] = stage
                if not running:
                    raise ValueError("demo: no stage can start (their `after` stages are not "
                                     f"in the chain): {[s.name for s in waiting]}")
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in finished:
                    stage = running.pop(future)
                    try:
                        records[stage.name] = future.result()
                        keys[stage.name] = records[stage.name].key
                    except Exception as err:  # noqa: BLE001 - raised once the others end
                        failure = failure or err
    finally:
        for variable, value in saved.items():
            if value is None:
                os.environ.pop(variable, None)
            else:
                os.environ[variable] = value
    if failure is not None:
        raise failure
    return [records[s.name] for s in stages]


def run_demo(cfg: DictConfig, log=print) -> DemoResult:
    """Run every stage (reusing finished ones unless `demo.force`), or those up to
    `demo.until`, then write the report of the stages that ran."""
    from vitacman.demo.report import write_report

    demo = OmegaConf.to_container(cfg.demo, resolve=True)
    stages = demo_stages(demo, int(cfg.seed))
    until = demo.get("until")
    if until:  # stop the chain after this stage (e.g. decide on val before scoring the test)
        names = [s.name for s in stages]
        if until not in names:
            raise ValueError(f"demo.until: no stage {until!r}; this chain's stages are {names}")
        stages = stages[:names.index(until) + 1]
    root = Path(demo["root"])
    root.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    force, quiet = bool(demo["force"]), bool(demo.get("quiet", False))
    jobs = int(demo.get("jobs") or 1)
    if jobs < 1:
        raise ValueError(f"demo.jobs must be at least 1, got {jobs}")
    if jobs == 1:
        keys: dict[str, str] = {}
        records = []
        for i, stage in enumerate(stages, 1):
            log(f"[{i}/{len(stages)}] {stage.title or stage.name}")
            record = run_stage(stage, root, keys, force=force, log=log, quiet=quiet)
            keys[stage.name] = record.key
            records.append(record)
    else:
        records = run_concurrently(stages, root, jobs, force, log, quiet)
    md, html = write_report(root, records, demo, rollout_stage_names(stages))
    return DemoResult(root, records, md, html, time.perf_counter() - start)
