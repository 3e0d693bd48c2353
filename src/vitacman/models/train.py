"""`vitacman-train` for the flow models: a composed config in, checkpoints out.

Writes into `<run dir>/checkpoints/`: `best.ckpt` (lowest `checkpoint.monitor`), `last.ckpt`
(resume with `ckpt_path=...`), `config.yaml` (the resolved config of the run) and `model.pt`
(the best weights as `{"model": state_dict, "name", "config"}`). `init_from=<checkpoint>`
starts a new run from a checkpoint's network weights.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import lightning.pytorch as pl
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from vitacman.models.checkpoints import (
    check_state,
    load_checkpoint_file,
    read_net_state,
    recorded_model_name,
)
from vitacman.models.lightning import FlowModule, export_weights


@dataclass(frozen=True)
class TrainResult:
    checkpoint_dir: Path
    best: Path
    last: Path
    weights: Path
    best_score: float | None
    is_global_zero: bool = True   # False on the other DDP ranks (they report nothing)
    metrics: dict[str, float] | None = None  # the last logged value of each metric


def module_class(kind: str) -> type[pl.LightningModule]:
    """The LightningModule of a model kind (`model.kind` in conf/model/*.yaml)."""
    if kind == "detector":
        from vitacman.models.detector.lightning import DetectorModule
        return DetectorModule
    return FlowModule


def build_module(cfg: DictConfig) -> pl.LightningModule:
    """The LightningModule of `cfg.model`: `name`, `kind`, `net` and its optional
    `optim`, `metrics`, `loss` sections as plain dicts (checkpoints hold no OmegaConf); a flow
    net's also records its training data's `num_points`."""
    model = OmegaConf.to_container(cfg.model, resolve=True)
    kind = model.get("kind", "vitacman")
    # a flow net records the density it trains at (what network_flow checks a run against)
    data = {} if kind == "detector" else {"data": {"num_points": int(cfg.datamodule.num_points)}}
    return module_class(kind)(
        model={k: model[k] for k in ("name", "kind", "net")}, optim=model.get("optim"),
        metrics=model.get("metrics"), loss=model.get("loss"), **data)


def resolved(cfg: DictConfig) -> DictConfig:
    """The run's config, interpolations resolved, without the `hydra` node."""
    return OmegaConf.create({
        key: OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value
        for key, value in cfg.items() if key != "hydra"})


def log_lightning_once() -> None:
    """Under Hydra (the root logger has handlers) Lightning's records reach the console and the
    run's log file through Hydra's handlers; the `lightning` package's own console handler
    would print each of them a second time, so it is removed (and the subpackages' own, which
    they add with propagation off when imported before logging is configured)."""
    if logging.getLogger().handlers:
        for name in ("lightning", "lightning.pytorch", "lightning.fabric"):
            package = logging.getLogger(name)
            for handler in list(package.handlers):
                package.removeHandler(handler)
            package.propagate = True


def start_from_weights(module: pl.LightningModule, path: str | Path) -> None:
    """Load the network weights of checkpoint `path` into `module.net` (a fine-tune, or more
    epochs under a fresh schedule); ValueError when a parameter is missing or of another shape."""
    config, state = read_net_state(path)
    check_state(module.net, state, f"init_from {path}", module.model_name,
                (config or {}).get("name"))
    module.net.load_state_dict(state)


def averages_weights(target: str | None) -> bool:
    """Whether a callback's `_target_` is a Lightning weight-averaging callback (EMA, SWA)."""
    from hydra.utils import get_class
    from lightning.pytorch.callbacks import WeightAveraging

    return bool(target) and issubclass(get_class(target), WeightAveraging)


def _require_averaging(cfg: DictConfig, ckpt_path: str) -> None:
    """A checkpoint written with averaged weights resumes only with a weight-averaging
    callback: its raw weights would be lost otherwise."""
    if not any(c is not None and averages_weights(c.get("_target_"))
               for c in (cfg.get("callbacks") or {}).values()):
        raise ValueError(f"ckpt_path {ckpt_path} was written with averaged weights "
                         "(callbacks=ema): resume it with callbacks=ema, or its raw "
                         "weights are lost")


def run_training(cfg: DictConfig) -> TrainResult:
    """Train `cfg.model` on `cfg.datamodule`; FileNotFoundError / ValueError on bad input."""
    ckpt_path, init_from = cfg.get("ckpt_path"), cfg.get("init_from")
    if ckpt_path is not None and init_from is not None:
        raise ValueError("ckpt_path resumes a run (weights, optimizer, schedule, epoch) and "
                         "init_from starts a new one from a run's weights: give one of them")
    for key, path in (("ckpt_path", ckpt_path), ("init_from", init_from)):
        if path is None:
            continue
        if not Path(path).is_file():
            raise FileNotFoundError(f"{key} {path} does not exist")
        ckpt = load_checkpoint_file(path)
        found = recorded_model_name(ckpt)
        if found != cfg.model.name:
            raise ValueError(f"{key} {path} is a checkpoint of model {found!r}, "
                             f"this run trains {cfg.model.name!r}")
        if key == "ckpt_path" and "current_model_state" in ckpt:
            _require_averaging(cfg, path)
        del ckpt
    detector = cfg.model.get("kind") == "detector"
    if detector != cfg.datamodule.get("_target_", "").endswith("DetectionDataModule"):
        raise ValueError(f"model={cfg.model.name} trains on "
                         + ("the COCO export: add datamodule=coco (experiment=detector_smoke "
                            "sets both)" if detector else "point clouds: use datamodule=default")
                         + f"; got datamodule {cfg.datamodule.get('_target_')}")
    if detector and cfg.datamodule.get("crops"):
        recorded = (cfg.model.net.get("part_crops") or {}).get("margin")
        if recorded != cfg.datamodule.crops.get("margin"):
            raise ValueError(f"datamodule.crops.margin {cfg.datamodule.crops.get('margin')} "
                             f"must equal model.net.part_crops.margin {recorded}: the handle "
                             "detector's checkpoint records the margin its crops were cut with")
    net_margin = (cfg.model.get("net") or {}).get("crop_margin")
    if not detector and cfg.datamodule.get("crop_margin") != net_margin:
        raise ValueError(f"datamodule.crop_margin {cfg.datamodule.get('crop_margin')} must "
                         f"equal model.net.crop_margin {net_margin}: the checkpoint records "
                         "the window its net saw (set model.net.crop_margin)")
    log_lightning_once()
    pl.seed_everything(int(cfg.seed), workers=True)
    datamodule = instantiate(cfg.datamodule)
    datamodule.setup("fit")
    module = build_module(cfg)
    if init_from is not None:
        start_from_weights(module, init_from)

    run_dir = Path(cfg.paths.run_dir)
    ckpt_dir = run_dir / "checkpoints"
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(resolved(cfg), ckpt_dir / "config.yaml")

    checkpoint = pl.callbacks.ModelCheckpoint(
        dirpath=ckpt_dir, filename="best", monitor=cfg.checkpoint.monitor,
        mode=cfg.checkpoint.mode, save_top_k=cfg.checkpoint.save_top_k, save_last=True,
        auto_insert_metric_name=False, enable_version_counter=False)
    loggers = [instantiate(c) for c in (cfg.get("logger") or {}).values()]
    extra = [instantiate(c) for c in (cfg.get("callbacks") or {}).values() if c is not None]
    trainer = instantiate(cfg.trainer, logger=loggers or False, callbacks=[checkpoint, *extra])
    trainer.fit(module, datamodule=datamodule, ckpt_path=ckpt_path)

    best = Path(checkpoint.best_model_path or checkpoint.last_model_path)
    weights = ckpt_dir / "model.pt"
    if trainer.is_global_zero:
        cls = module_class(cfg.model.get("kind", "vitacman"))
        export_weights(cls.load_from_checkpoint(best, map_location="cpu", weights_only=True),
                       weights)
    score = checkpoint.best_model_score
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items() if v.numel() == 1}
    return TrainResult(ckpt_dir, best, Path(checkpoint.last_model_path), weights,
                       None if score is None else float(score), trainer.is_global_zero, metrics)
