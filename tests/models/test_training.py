"""Training end to end on a generated dataset: the val loss falls well below that of a zero
prediction, checkpoints reload (weights_only) and predict the same, a run resumes."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf
from tests.models.conftest import train_overrides

from vitacman.config import compose
from vitacman.data.datamodule import FlowDataModule, FlowPartDataset
from vitacman.models.averaging import recompute_batchnorm
from vitacman.models.lightning import FlowModule
from vitacman.models.losses import vitacman_flow_loss
from vitacman.models.nets import load_flow_model
from vitacman.models.train import run_training

ONE_THREAD = {**os.environ, "OMP_NUM_THREADS": "1"}  # see conftest._one_thread


def val_losses(net, dataset: Path) -> tuple[float, float]:
    """(the model's val loss, a zero prediction's) over the val split, 512-point clouds."""
    dm = FlowDataModule(dataset, num_points=512, batch_size=8, seed=0)
    dm.setup()
    ours = zero = 0.0
    with torch.no_grad():
        for batch in dm.val_dataloader():
            pred = net.eval()(batch["points"], batch["normals"], batch["mask"])
            ours += vitacman_flow_loss(pred, batch["flow"])["loss"].item()
            zero += vitacman_flow_loss(torch.zeros_like(pred), batch["flow"])["loss"].item()
    return ours, zero


@pytest.fixture(scope="module")
def trained(synthetic_dataset, tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("train_run")
    cfg = compose("train", train_overrides(synthetic_dataset, run_dir, epochs=8)
                  + ["model.optim.lr=3e-3"])
    return cfg, run_training(cfg)


def test_val_loss_well_below_a_zero_prediction(trained, synthetic_dataset):
    _, result = trained
    ours, zero = val_losses(load_flow_model(result.weights), synthetic_dataset)
    assert ours < 0.7 * zero, (ours, zero)


def test_checkpoints_record_the_training_density(trained, tmp_path):
    """Each file carries the density it was trained at, also away from its run's folder."""
    import shutil

    from vitacman.models.checkpoints import trained_density

    cfg, result = trained
    for path in (result.best, result.weights):
        alone = shutil.copy(path, tmp_path / path.name)  # no config.yaml beside it
        assert trained_density(alone) == cfg.datamodule.num_points == 512, path


def test_checkpoints_config_and_logs_are_written(trained):
    cfg, result = trained
    assert result.best.name == "best.ckpt" and result.last.name == "last.ckpt"
    assert result.best.exists() and result.last.exists() and result.weights.exists()
    saved = OmegaConf.load(result.checkpoint_dir / "config.yaml")
    assert saved.model.name == "flownet" and saved.datamodule.num_points == 512
    assert "hydra" not in saved
    metrics = (Path(cfg.paths.run_dir) / "csv" / "version_0" / "metrics.csv").read_text()
    for key in ("train/magnitude", "train/direction", "val/magnitude", "val/direction",
                "val/epe", "val/angle_deg"):
        assert key in metrics.splitlines()[0]


def test_checkpoint_reloads_weights_only_and_predicts_the_same(trained, synthetic_dataset):
    _, result = trained
    ckpt = torch.load(result.best, map_location="cpu", weights_only=True)
    module = FlowModule(**ckpt["hyper_parameters"]).eval()
    module.load_state_dict(ckpt["state_dict"])
    exported = torch.load(result.weights, weights_only=True)
    assert set(exported) >= {"model", "name", "config"} and exported["name"] == "flownet"
    from_file = load_flow_model(result.weights)
    from_ckpt = load_flow_model(result.best, expect_name="flownet")
    dm = FlowDataModule(synthetic_dataset, num_points=512, batch_size=4)
    dm.setup()
    batch = next(iter(dm.val_dataloader()))
    args = batch["points"], batch["normals"], batch["mask"]
    with torch.no_grad():
        a, b, c = module(*args), from_file(*args), from_ckpt(*args)
    assert a.abs().max() > 0
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    torch.testing.assert_close(a, c, rtol=0, atol=0)


def test_resume_from_last(trained, synthetic_dataset, tmp_path):
    _, result = trained
    before = torch.load(result.last, map_location="cpu", weights_only=True)
    cfg = compose("train", train_overrides(synthetic_dataset, tmp_path, epochs=9)
                  + [f"ckpt_path={result.last}"])
    resumed = run_training(cfg)
    after = torch.load(resumed.last, map_location="cpu", weights_only=True)
    assert before["epoch"] == 7 and after["epoch"] == 8
    assert after["global_step"] > before["global_step"]


def test_init_from_starts_a_new_run_from_the_weights(trained, synthetic_dataset, tmp_path):
    """With lr 0 the new run cannot move its parameters: its best weights are the source's
    (the batch-norm statistics alone follow the new epoch's batches), its epoch count starts
    anew."""
    _, result = trained
    cfg = compose("train", train_overrides(synthetic_dataset, tmp_path, epochs=1)
                  + [f"init_from={result.best}", "model.optim.lr=0.0"])
    started = run_training(cfg)
    source = torch.load(result.weights, weights_only=True)["model"]
    new = torch.load(started.weights, weights_only=True)["model"]
    assert source.keys() == new.keys()
    for key in (k for k in source if "running_" not in k and "num_batches" not in k):
        torch.testing.assert_close(new[key], source[key], rtol=0, atol=0, msg=key)
    assert torch.load(started.last, map_location="cpu", weights_only=True)["epoch"] == 0


def test_init_from_is_checked(trained, synthetic_dataset, tmp_path):
    _, result = trained
    base = train_overrides(synthetic_dataset, tmp_path, epochs=1)
    with pytest.raises(ValueError, match="give one of them"):
        run_training(compose("train", base + [f"init_from={result.best}",
                                              f"ckpt_path={result.last}"]))
    with pytest.raises(ValueError, match="init_from .* checkpoint of model 'flownet'"):
        run_training(compose("train", train_overrides(synthetic_dataset, tmp_path, epochs=1,
                                                      model="flowbot3d")
                             + [f"init_from={result.best}"]))
    with pytest.raises(ValueError, match=r"init_from .*: does not fit model 'flownet' .*first: "
                                         r"sa1.mlps.0.0.weight is \(\d+, 7, 1, 1\) in the file, "
                                         r"\(\d+, 4, 1, 1\) in the model"):
        run_training(compose("train", base + [f"init_from={result.best}",
                                              "model.net.in_features=[mask]"]))
    with pytest.raises(FileNotFoundError, match="init_from"):
        run_training(compose("train", base + [f"init_from={tmp_path / 'nope.ckpt'}"]))


def test_a_net_trained_on_part_windows_records_its_margin(synthetic_dataset, tmp_path):
    """model.net.crop_margin reaches the datamodule and the checkpoint (what `network_flow`
    crops with); a datamodule set apart from the model is refused."""
    base = train_overrides(synthetic_dataset, tmp_path, epochs=1)
    result = run_training(compose("train", base + ["model.net.crop_margin=0.1"]))
    assert load_flow_model(result.best).crop_margin == 0.1
    assert load_flow_model(result.weights).crop_margin == 0.1
    with pytest.raises(ValueError, match="must equal model.net.crop_margin"):
        run_training(compose("train", base + ["datamodule.crop_margin=0.1"]))


def test_a_net_trains_on_the_union_of_two_datasets(synthetic_dataset, tmp_path):
    """datamodule.more_datasets: the trainings of demo.train.data=both (real and procedural
    views together) run through the entry point's config and count both datasets' views."""
    from hydra.utils import instantiate
    from tests.models.conftest import write_synthetic_dataset

    other = tmp_path / "other"
    write_synthetic_dataset(other, n_train=4, n_val=2, seed=3, prefix="proc")
    cfg = compose("train", train_overrides(synthetic_dataset, tmp_path / "run", epochs=1)
                  + [f"datamodule.more_datasets=[{other}]"])
    dm = instantiate(cfg.datamodule)
    alone = FlowDataModule(synthetic_dataset, num_points=cfg.datamodule.num_points)
    dm.setup()
    alone.setup()
    assert len(dm.train_set) == len(alone.train_set) + 2 * 4
    assert run_training(cfg).best.is_file()


def test_a_checkpoint_of_another_model_is_refused(trained, synthetic_dataset, tmp_path):
    _, result = trained
    cfg = compose("train", train_overrides(synthetic_dataset, tmp_path, model="flowbot3d")
                  + [f"ckpt_path={result.last}"])
    with pytest.raises(ValueError, match="checkpoint of model 'flownet'"):
        run_training(cfg)
    with pytest.raises(ValueError, match="not 'flowbot3d'"):
        load_flow_model(result.weights, expect_name="flowbot3d")
    with pytest.raises(FileNotFoundError):
        run_training(compose("train", train_overrides(synthetic_dataset, tmp_path)
                             + [f"ckpt_path={tmp_path / 'nope.ckpt'}"]))


def test_flowbot3d_trains_on_normalised_flow(synthetic_dataset, tmp_path):
    result = run_training(compose("train", train_overrides(synthetic_dataset, tmp_path, epochs=1,
                                                           model="flowbot3d")))
    ckpt = torch.load(result.best, weights_only=True)
    assert ckpt["hyper_parameters"]["model"]["kind"] == "flowbot3d"
    metrics = (tmp_path / "csv" / "version_0" / "metrics.csv").read_text().splitlines()[0]
    assert "val/mse" in metrics and "val/angle_deg" in metrics


@pytest.mark.parametrize("model", ["flownet", "flownet_no_normal", "flowbot3d"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ablation_sweep_composes(model, seed):
    cfg = compose("train", ["experiment=flownet_paper", f"model={model}", f"seed={seed}"])
    assert cfg.model.name == model and cfg.seed == seed
    assert cfg.datamodule.batch_size == 32 and cfg.model.optim.lr == 1e-3
    assert cfg.datamodule.num_points == 8192 and cfg.trainer.accelerator == "gpu"
    assert list(cfg.model.net.in_features) == (["mask", "normals"] if model == "flownet"
                                               else ["mask"])
    OmegaConf.to_container(cfg.model, resolve=True)


def test_cli_bad_dataset_exits_1_without_traceback(tmp_path):
    bin_dir = Path(sys.executable).parent
    done = subprocess.run([str(bin_dir / "vitacman-train"), "experiment=flownet_smoke",
                           f"datamodule.dataset={tmp_path / 'missing'}", "logger=none",
                           f"paths.output_dir={tmp_path}"],
                          capture_output=True, text=True, timeout=120, env=ONE_THREAD)
    assert done.returncode == 1, done.stderr
    assert "no dataset at" in done.stderr and "Traceback" not in done.stderr + done.stdout


@pytest.mark.slow
def test_cli_trains_and_prints_the_checkpoint(synthetic_dataset, tmp_path):
    bin_dir = Path(sys.executable).parent
    args = [a for a in train_overrides(synthetic_dataset, tmp_path, epochs=1)
            if not a.startswith("paths.run_dir")]
    done = subprocess.run([str(bin_dir / "vitacman-train"), *args,
                           f"paths.output_dir={tmp_path}"],
                          capture_output=True, text=True, timeout=300, env=ONE_THREAD)
    assert done.returncode == 0, done.stderr
    assert "best checkpoint" in done.stdout
    (ckpt,) = (tmp_path / "train" / "runs").glob("*/checkpoints/best.ckpt")
    assert (ckpt.parent / "config.yaml").exists()


@pytest.mark.slow
def test_ddp_on_two_cpu_processes(synthetic_dataset, tmp_path):
    bin_dir = Path(sys.executable).parent
    args = [a for a in train_overrides(synthetic_dataset, tmp_path, epochs=1)
            if not a.startswith(("paths.run_dir", "trainer.deterministic"))]
    done = subprocess.run([str(bin_dir / "vitacman-train"), *args, f"paths.output_dir={tmp_path}",
                           "trainer=ddp", "trainer.accelerator=cpu", "trainer.devices=2",
                           "trainer.sync_batchnorm=false"],
                          capture_output=True, text=True, timeout=300, env=ONE_THREAD)
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("best checkpoint") == 1  # rank 0 reports
    (weights,) = (tmp_path / "train" / "runs").glob("*/checkpoints/model.pt")
    assert torch.load(weights, weights_only=True)["name"] == "flownet"


def test_cached_views_give_the_same_samples_and_are_read_once(synthetic_dataset):
    manifest = synthetic_dataset / "manifest.json"
    plain = FlowPartDataset(manifest, "train", 256, seed=3, augment={"rotate_deg": 20.0})
    cached = FlowPartDataset(manifest, "train", 256, seed=3, augment={"rotate_deg": 20.0},
                             cache_views=True)
    for epoch in (0, 1):
        plain.set_epoch(epoch)
        cached.set_epoch(epoch)
        for i in range(len(plain)):
            a, b = plain[i], cached[i]
            for key in ("points", "normals", "mask", "flow", "joint_axis", "joint_origin"):
                np.testing.assert_array_equal(a[key], b[key])
    assert len(cached.cache) == len({int(v) for v, _ in cached.index}) < len(cached)


def test_the_datamodule_sets_torch_threads(synthetic_dataset):
    before = torch.get_num_threads()
    try:
        FlowDataModule(synthetic_dataset, num_points=64, torch_threads=2).setup()
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)


def test_lightning_messages_print_once_under_hydra_logging(caplog):
    """With a root handler (Hydra's), the `lightning` package's own console handler goes."""
    import logging

    from vitacman.models.train import log_lightning_once

    package = logging.getLogger("lightning")
    own = logging.StreamHandler()
    package.addHandler(own)
    try:
        with caplog.at_level(logging.INFO):          # caplog's handler sits on the root
            log_lightning_once()
            logging.getLogger("lightning.pytorch.test").info("once")
        assert own not in package.handlers and not package.handlers
        assert [r.getMessage() for r in caplog.records].count("once") == 1
    finally:
        package.removeHandler(own)


@pytest.mark.parametrize("debug", ["fdr", "limit", "overfit"])
def test_debug_configs_run(synthetic_dataset, tmp_path, debug):
    """conf/debug/: one training batch (fdr), 2 batches for 3 epochs (limit), the same 3 batches
    for 20 epochs (overfit); each run ends with its checkpoint and weights."""
    import torch

    from vitacman.config import compose
    from vitacman.models.train import run_training

    overrides = [o for o in train_overrides(synthetic_dataset, tmp_path, epochs=1)
                 if not o.startswith(("trainer.max_epochs", "logger="))]
    result = run_training(compose("train", [*overrides, f"debug={debug}"]))
    assert result.weights.is_file()
    state = torch.load(result.last, map_location="cpu", weights_only=True)
    steps = {"fdr": 1, "limit": 3 * 2, "overfit": 20 * 3}[debug]
    assert state["global_step"] == steps


@pytest.mark.slow
def test_a_training_study_returns_the_validation_direction_error(synthetic_dataset, tmp_path):
    """hparams_search=flownet: an Optuna study whose trials are trainings, each returning its
    val/angle_deg; the sweep folder keeps the winner. A metric never logged is one clear line."""
    from omegaconf import OmegaConf

    bin_dir = Path(sys.executable).parent
    args = [a for a in train_overrides(synthetic_dataset, tmp_path, epochs=1)
            if not a.startswith("paths.run_dir")]
    sweep = tmp_path / "study"
    done = subprocess.run([str(bin_dir / "vitacman-train"), "-m", "hparams_search=flownet", *args,
                           "logger=none", "hydra.sweeper.n_trials=2",
                           "hydra.sweeper.sampler.n_startup_trials=2",
                           f"hydra.sweep.dir={sweep}"],
                          capture_output=True, text=True, timeout=300, env=ONE_THREAD)
    assert done.returncode == 0, done.stderr[-2000:]
    best = OmegaConf.load(sweep / "optimization_results.yaml")
    assert set(best.best_params) == {"model.optim.lr", "model.optim.weight_decay",
                                     "model.net.dropout"}
    assert 0.0 <= best.best_value <= 180.0
    assert len(list(sweep.glob("*/checkpoints/best.ckpt"))) == 2
    wrong = subprocess.run([str(bin_dir / "vitacman-train"), *args, "logger=none",
                            "optimized_metric=val/nothing", f"paths.output_dir={tmp_path}"],
                           capture_output=True, text=True, timeout=300, env=ONE_THREAD)
    assert wrong.returncode == 1 and "optimized_metric=val/nothing was not logged" in wrong.stderr


@pytest.mark.slow
def test_the_callbacks_group_adds_lightning_callbacks(synthetic_dataset, tmp_path):
    """callbacks=early_stopping with a threshold every loss passes stops after the first
    validation, of three epochs asked; callbacks=all composes both callbacks."""
    import csv

    assert set(compose("train", ["callbacks=all"]).callbacks) == {"early_stopping", "lr_monitor"}
    assert not compose("train").callbacks
    cfg = compose("train", [*train_overrides(synthetic_dataset, tmp_path, epochs=3),
                            "callbacks=early_stopping",
                            "callbacks.early_stopping.stopping_threshold=1.0e9"])
    run_training(cfg)
    (metrics,) = tmp_path.rglob("metrics.csv")
    epochs = {int(row["epoch"]) for row in csv.DictReader(metrics.open()) if row["epoch"]}
    assert epochs == {0}


@pytest.mark.slow
def test_ema_callback_validates_and_saves_the_averaged_weights(synthetic_dataset, tmp_path):
    """callbacks=ema: best.ckpt's state_dict is the averaged net (not the raw one it keeps as
    current_model_state) with batch-norm statistics measured on it, its recorded val loss is
    the averaged net's, model.pt is it, and a resumed run continues the average."""
    import lightning.pytorch as pl
    from hydra.utils import instantiate

    cfg = compose("train", [*train_overrides(synthetic_dataset, tmp_path, epochs=2),
                            "callbacks=ema", "callbacks.ema.decay=0.9"])
    result = run_training(cfg)
    ckpt = torch.load(result.best, map_location="cpu", weights_only=True)
    averaged, raw = ckpt["state_dict"], ckpt["current_model_state"]
    assert set(averaged) == set(raw)
    assert any(not torch.equal(averaged[k], raw[k]) for k in averaged if k.startswith("net."))
    (score,) = [v["best_model_score"] for k, v in ckpt["callbacks"].items()
                if k.startswith("ModelCheckpoint")]

    def val_loss(state: dict) -> float:
        module = FlowModule(**ckpt["hyper_parameters"])
        module.load_state_dict(state)
        dm = instantiate(cfg.datamodule)
        (out,) = pl.Trainer(accelerator="cpu", logger=False, enable_progress_bar=False,
                            enable_model_summary=False).validate(module, datamodule=dm,
                                                                 verbose=False)
        return out["val/loss"]

    assert val_loss(averaged) == pytest.approx(float(score), rel=1e-5)
    assert val_loss(raw) != pytest.approx(float(score), rel=1e-5)
    # its batch-norm statistics were measured on the averaged weights, on the epoch's clouds
    module = FlowModule(**ckpt["hyper_parameters"])
    module.load_state_dict(averaged)
    dm = instantiate(cfg.datamodule)
    dm.setup()
    dm.train_set.set_epoch(ckpt["epoch"])
    assert recompute_batchnorm(module, dm.train_dataloader(), cfg.callbacks.ema.refresh_batches)
    stats = [k for k in averaged if k.endswith(("running_mean", "running_var"))]
    assert stats
    for k in stats:
        torch.testing.assert_close(module.state_dict()[k], averaged[k])
    assert any(not torch.equal(averaged[k], raw[k]) for k in stats)
    exported = load_flow_model(result.weights).state_dict()
    for k, v in exported.items():
        torch.testing.assert_close(v, averaged[f"net.{k}"], rtol=0, atol=0)
    # a resumed run goes on from both: the raw weights and the average (one update a step)
    last = torch.load(result.last, map_location="cpu", weights_only=True)
    assert int(last["averaging_state"]["n_averaged"]) == last["global_step"]
    resumed = run_training(compose("train", [
        *train_overrides(synthetic_dataset, tmp_path / "resumed", epochs=3), "callbacks=ema",
        "callbacks.ema.decay=0.9", f"ckpt_path={result.last}"]))
    after = torch.load(resumed.last, map_location="cpu", weights_only=True)
    assert after["epoch"] == last["epoch"] + 1
    assert int(after["averaging_state"]["n_averaged"]) == after["global_step"]
    with pytest.raises(ValueError, match="resume it with callbacks=ema"):
        run_training(compose("train", [
            *train_overrides(synthetic_dataset, tmp_path / "plain", epochs=3),
            f"ckpt_path={result.last}"]))
