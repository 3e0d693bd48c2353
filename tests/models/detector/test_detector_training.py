"""A tiny detector overfits a handful of generated images (vitacman-train's code path, then
vitacman-eval's); its checkpoints reload with weights_only and predict the same."""

import json

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf
from tests.models.detector.conftest import TINY_NET, synthetic_view, write_synthetic_coco

from vitacman.config import compose
from vitacman.eval.detection import run_eval
from vitacman.models.detector.lightning import DetectorModule
from vitacman.models.detector.predictor import load_detector, postprocess
from vitacman.models.train import run_training


def tiny_train_config(dataset, run_dir, epochs: int):
    cfg = compose("train", [
        "experiment=detector_smoke", f"datamodule.dataset={dataset}", f"paths.run_dir={run_dir}",
        "logger=none", f"trainer.max_epochs={epochs}", "+trainer.enable_progress_bar=false",
        "+trainer.enable_model_summary=false", "+trainer.num_sanity_val_steps=0",
        "trainer.check_val_every_n_epoch=50", "datamodule.batch_size=6",
        "datamodule.num_workers=0", "model.optim.lr=1e-3", "model.optim.warmup_steps=10",
        "datamodule.augment.crop_scale=[1.0,1.0]", "datamodule.augment.hflip=0.0",
        "model.net.head.select_per_class=true"])
    cfg.model.net = OmegaConf.merge(cfg.model.net, TINY_NET)
    return cfg


@pytest.fixture(scope="module")
def overfit(tmp_path_factory):
    root = write_synthetic_coco(tmp_path_factory.mktemp("synthetic_coco"), n_images=6)
    run_dir = tmp_path_factory.mktemp("detector_run")
    result = run_training(tiny_train_config(root, run_dir, epochs=250))  # 250 steps of 6 images
    return root, result


def test_tiny_detector_overfits_to_high_map(overfit, tmp_path):
    root, result = overfit
    cfg = compose("eval", ["eval=detection", f"eval.checkpoint={result.weights}",
                           f"eval.dataset={root}", "eval.progress=false"])
    summary = run_eval(cfg, tmp_path)
    assert "boxes, all" in summary
    boxes = json.loads((tmp_path / "results.json").read_text())["bbox"]
    # detector_smoke's head (spatial prior, dense proposals, varifocal) with per-class
    # selection measured 0.89 (seed 0; handle AP50 1.0); with the top 30 by max score instead
    # 0.68 (handle AP50 0.45: door tokens crowd the handles out); with the earlier
    # Hungarian proposals at 16-px patches 0.76-0.89 over seeds 0-3
    assert boxes["all"]["mAP"] >= 0.7
    assert boxes["movable"]["AP50"] >= 0.95 and boxes["holdable"]["AP50"] >= 0.6


def test_checkpoints_reload_and_predict_the_same(overfit):
    root, result = overfit
    module = DetectorModule.load_from_checkpoint(result.best, map_location="cpu",
                                                 weights_only=True).eval()
    images = [synthetic_view(np.random.default_rng(0), i, "test")["rgb"] for i in range(2)]
    batch = torch.stack([torch.from_numpy(im).permute(2, 0, 1).float() / 255 for im in images])
    with torch.no_grad():
        out = module(batch)
    for path in (result.best, result.weights):
        detector = load_detector(path)
        for i, dets in enumerate(detector.predict_batch(images)):
            ref = postprocess(out["logits"][-1][i], out["boxes"][-1][i], images[i].shape[:2],
                              detector.settings)
            assert len(dets) == len(ref) > 0
            np.testing.assert_allclose(dets.boxes_xyxy, ref.boxes_xyxy, atol=1e-4)
            np.testing.assert_array_equal(dets.labels, ref.labels)
            np.testing.assert_allclose(dets.scores, ref.scores, atol=1e-5)
    single = load_detector(result.weights).predict(images[0])
    assert single.image_size == (96, 128) and set(single.labels) <= {1, 2}


def test_a_flow_checkpoint_is_refused(tmp_path):
    torch.save({"model": {}, "name": "flownet", "config": {"name": "flownet",
                                                           "kind": "vitacman"}},
               tmp_path / "flow.pt")
    with pytest.raises(ValueError, match="not a detector"):
        load_detector(tmp_path / "flow.pt")


def test_crops_cut_with_another_margin_than_the_checkpoint_records_are_refused(tmp_path):
    root = write_synthetic_coco(tmp_path / "data", n_images=2, splits=("train", "val"))
    cfg = compose("train", ["experiment=detector_handles", f"datamodule.dataset={root}",
                            f"paths.run_dir={tmp_path / 'run'}", "logger=none",
                            "datamodule.crops.margin=0.3"])
    with pytest.raises(ValueError, match="must equal model.net.part_crops.margin 0.15"):
        run_training(cfg)
