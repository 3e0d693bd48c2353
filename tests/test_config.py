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


def test_every_search_and_debug_file_keeps_its_keys_types():
    """(The experiment files are checked where tests/test_experiments.py runs them.)"""
    primary = {"flownet": "train", "direction_estimator": "eval",
               "direction_estimator_no_normal": "eval"}
    files = [("hparams_search", p.stem, primary[p.stem])
             for p in (CONF_DIR / "hparams_search").glob("*.yaml")]
    files += [("debug", p.stem, "train") for p in (CONF_DIR / "debug").glob("*.yaml")]
    for group, name, config in files:
        compose(config, [f"{group}={name}"], check_types=True)


def _user_experiment(tmp_path, text: str) -> str:
    """A user's experiment file `experiment=mine` in a search-path folder; its override."""
    (tmp_path / "experiment").mkdir()
    (tmp_path / "experiment" / "mine.yaml").write_text("# @package _global_\n" + text)
    return f"hydra.searchpath=[file://{tmp_path}]"


def test_an_experiment_file_of_the_wrong_type_is_one_line(tmp_path):
    path = _user_experiment(tmp_path, "eval:\n  protocol:\n    min_points: abc\n")
    with pytest.raises(ValueError) as err:
        compose("eval", [path, "experiment=mine"], check_types=True)
    assert str(err.value) == ("eval.protocol.min_points must be an integer, got 'abc' (its "
                              "default is 50); set by experiment=mine (eval config)")
    # the command line's value wins, and it is the one checked
    compose("eval", [path, "experiment=mine", "eval.protocol.min_points=10"], check_types=True)
    with pytest.raises(ValueError, match="from the override 'eval.protocol.min_points=x'"):
        compose("eval", [path, "experiment=mine", "eval.protocol.min_points=x"], check_types=True)


def test_an_experiment_that_switches_a_group_is_checked_against_that_group(tmp_path):
    path = _user_experiment(tmp_path, "defaults:\n  - override /eval: rollout\n"
                                      "eval:\n  controllers: tacman\n")
    with pytest.raises(ValueError, match=r"^eval.controllers must be a list, got 'tacman' "
                                         r"\(its default is \['tacman', 'open_loop', 'oracle'\]\)"):
        compose("eval", [path, "experiment=mine"], check_types=True)


@pytest.mark.parametrize("variant,sign_from", [("vitacman_signed", "mean_flow"),
                                               ("vitacman_normal_signed", "normals")])
def test_a_variant_of_ours_follows_ours_settings(variant, sign_from):
    """A variant added beside Ours takes Ours' checkpoint, points, passes and neighbourhood,
    also when they are set on the command line, and differs only in its sign rule."""
    cfg = compose("eval", [f"+method@eval.methods.{variant}={variant}",
                           "eval.methods.vitacman.checkpoint=/nets/best.ckpt",
                           "eval.methods.vitacman.num_points=1024",
                           "eval.methods.vitacman.passes=8",
                           "eval.methods.vitacman.estimator.k=128"])
    ours, other = cfg.eval.methods.vitacman, cfg.eval.methods[variant]
    assert other.name == variant and other.checkpoint == ours.checkpoint == "/nets/best.ckpt"
    assert (other.num_points, other.passes, other.estimator.k) == (1024, 8, 128)
    estimator = instantiate(other.estimator)
    assert estimator.k == 128 and estimator.sign_from == sign_from
    assert instantiate(ours.estimator).sign_from is None
