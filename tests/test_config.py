"""The Hydra configs compose, instantiate and sweep the way the README says."""

import lightning.pytorch as pl
import pytest
from hydra.utils import instantiate
from omegaconf import OmegaConf

from vitacman.config import CONF_DIR, ROOT_DIR, compose

PRIMARY = ["assets", "build", "train", "eval", "infer", "demo"]


@pytest.mark.parametrize("name", PRIMARY)
def test_every_primary_config_composes_and_resolves(name):
    cfg = compose(name)
    assert cfg.task_name == name
    assert cfg.paths.root_dir == str(ROOT_DIR)
    assert cfg.paths.data_dir == str(ROOT_DIR / "data")
    run_dir = cfg.hydra.run.dir
    assert run_dir.startswith(str(ROOT_DIR / "outputs" / name / "runs"))
    assert cfg.hydra.sweep.dir.startswith(str(ROOT_DIR / "outputs" / name / "multirun"))
    OmegaConf.to_container(cfg, resolve=False)


def test_cpu_trainer_instantiates_and_gpu_ddp_compose(tmp_path):
    cfg = compose("train", ["trainer=cpu", f"trainer.default_root_dir={tmp_path}",
                            "trainer.max_epochs=1"])
    trainer = instantiate(cfg.trainer, logger=False, enable_checkpointing=False)
    assert isinstance(trainer, pl.Trainer) and trainer.max_epochs == 1
    gpu = compose("train", ["trainer=gpu"]).trainer
    assert gpu.accelerator == "gpu" and gpu.devices == 1
    ddp = compose("train", ["trainer=ddp", "trainer.devices=8", "trainer.num_nodes=2"]).trainer
    assert ddp.strategy == "ddp" and ddp.devices == 8 and ddp.num_nodes == 2


def test_loggers_instantiate(tmp_path):
    csv = compose("train", ["logger=csv", f"logger.csv.save_dir={tmp_path}"]).logger
    logger = instantiate(csv.csv)
    logger.log_metrics({"loss": 1.5}, step=0)
    logger.save()
    assert (tmp_path / "csv").exists()
    wandb = compose("train", [f"logger.wandb.save_dir={tmp_path}"]).logger.wandb
    assert wandb.offline is True  # never reaches for the network by default
    assert compose("train", ["logger=none"]).logger == {}


def test_launchers_compose():
    joblib = compose("eval", ["hydra/launcher=joblib"]).hydra.launcher
    assert joblib._target_.endswith("JoblibLauncher")
    slurm = compose("eval", ["hydra/launcher=submitit_slurm", "hydra.launcher.partition=gpu",
                             "hydra.launcher.gpus_per_node=4"]).hydra.launcher
    assert slurm._target_.endswith("SlurmLauncher") and slurm.partition == "gpu"


def test_experiment_files_are_global_packages():
    for path in sorted((CONF_DIR / "experiment").glob("*.yaml")):
        assert path.read_text().startswith("# @package _global_"), path.name
    cfg = compose("eval", ["experiment=realtime_direction"])
    assert cfg.eval.methods.vitacman.estimator.max_samples == 1024
    assert compose("eval").eval.methods.vitacman.estimator.max_samples is None
