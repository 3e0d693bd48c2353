"""Every experiment of conf/experiment/ composes and runs, shrunk, on the tiny demo's dataset,
assets and checkpoints (the way lightning-hydra-template tests its experiments): no
experiment config rots. Shrinking changes sizes and devices, never what is computed."""

import csv
import importlib
import json

import pytest

from vitacman.config import CONF_DIR, compose
from vitacman.demo.pipeline import METHOD_OF_MODEL
from vitacman.models.train import run_training

pytestmark = pytest.mark.slow

TRAIN = ["trainer=cpu", "trainer.precision=32-true", "trainer.max_epochs=1",
         "+trainer.limit_train_batches=2", "+trainer.limit_val_batches=1",
         "+trainer.enable_progress_bar=false", "+trainer.enable_model_summary=false",
         "logger=none", "datamodule.batch_size=2", "datamodule.num_workers=0"]
FLOW = ["datamodule.num_points=256", "model.metrics.angle_samples=2"]
DETECTOR = ["model.net.image_size=[64,48]", "model.net.head.num_queries=10"]
DETECTOR_HIRES = ["model.net.image_size=[128,96]", "model.net.backbone_image_size=[64,48]",
                  "model.net.head.num_queries=10"]
DETECTOR_HANDLES = ["model.net.image_size=[64,64]", "model.net.head.num_queries=10"]
ROLLOUT = ["eval.max_parts=1", "eval.controllers=[tacman]", "eval.oracle_rotated_deg=[]",
           "eval.control.max_steps=20", "eval.gif.enabled=false", "eval.progress=false",
           "eval.render.width=320", "eval.render.height=240"]

# experiment -> (entry point's primary config, shrinking overrides)
EXPERIMENTS = {
    "flownet_smoke": ("train", FLOW),
    "flownet_smoke_wide": ("train", FLOW),
    "flownet_paper": ("train", FLOW),
    "detector_smoke": ("train", DETECTOR),
    "detector_cpu": ("train", DETECTOR),
    "detector_hires": ("train", DETECTOR_HIRES),
    "detector_handles": ("train", DETECTOR_HANDLES),
    "detector_paper": ("train", DETECTOR),
    "table_direction": ("eval", ["eval.progress=false"]),
    "table_direction_paper": ("eval", ["eval.progress=false"]),
    "table_direction_cpu": ("demo", []),  # vitacman-demo's chain, shrunk to the tiny demo's
    "rollouts_cpu": ("demo", ["demo.rollout.shards=1", "demo.rollout.variants={}",
                              "demo.rollout.partnet=false"]),  # + its rollout stage, tiny
    "realtime_direction": ("eval", ["eval.progress=false"]),
    "table_detector_paper": ("eval", ["eval.device=cpu", "eval.batch_size=2",
                                      "eval.progress=false", "eval.grid_images=2"]),
    "rollouts": ("eval", ROLLOUT),
    "rollouts_paper": ("eval", ROLLOUT),
}


# experiments on the real objects of ../shared/assets/partnet_mobility_public: their own tests
REAL_EXPERIMENTS = {"table_direction_real", "table_direction_real_procedural",
                    "table_direction_real_both", "detector_real", "detector_real_procedural",
                    "detector_real_both", "rollouts_real"}


def test_every_experiment_has_a_smoke_run():
    found = {p.stem for p in (CONF_DIR / "experiment").glob("*.yaml")}
    assert found == set(EXPERIMENTS) | REAL_EXPERIMENTS, "add the new experiment to EXPERIMENTS"


def _data_overrides(name: str, primary: str, demo, run_dir) -> list[str]:
    """Point an experiment at the tiny demo's outputs."""
    root = demo.root
    dataset = root / "dataset"
    if primary == "train":
        return [f"datamodule.dataset={dataset}", f"paths.run_dir={run_dir}"]
    methods = [f"eval.methods.{method}.{key}"
               for model, method in METHOD_OF_MODEL.items()
               for key in (f"checkpoint={root / f'train_{model}' / 'checkpoints' / 'best.ckpt'}",
                           "num_points=256")]
    if name.startswith("rollouts"):
        return [f"eval.assets_index={root / 'assets' / 'index.json'}", *methods]
    if name == "table_detector_paper":
        return [f"eval.dataset={dataset}"]
    return [f"eval.dataset={dataset / 'manifest.json'}", *methods]


@pytest.fixture(scope="module")
def detector_checkpoint(tiny_demo, tmp_path_factory):
    """The detector of experiment=detector_smoke, shrunk, trained on the tiny demo dataset."""
    _, demo = tiny_demo
    run_dir = tmp_path_factory.mktemp("detector_smoke")
    cfg = compose("train", ["experiment=detector_smoke", *TRAIN, *DETECTOR,
                            *_data_overrides("detector_smoke", "train", demo, run_dir)])
    return run_training(cfg)


@pytest.mark.parametrize("name", sorted(EXPERIMENTS))
def test_experiment_runs_shrunk(name, tiny_demo, detector_checkpoint, tmp_path):
    _, demo = tiny_demo
    primary, shrink = EXPERIMENTS[name]
    overrides = [f"experiment={name}", *(TRAIN if primary == "train" else []), *shrink,
                 *_data_overrides(name, primary, demo, tmp_path)]
    if name == "table_detector_paper":
        overrides.append(f"eval.checkpoint={detector_checkpoint.best}")
    if primary == "demo":  # the tiny demo's sizes: every stage of its run is reused
        from tests.conftest import tiny_demo_config

        from vitacman.demo import run_demo

        cfg = tiny_demo_config(demo.root, [f"experiment={name}", *shrink], check_types=True)
        assert cfg.task_name == name
        run_demo(cfg, log=lambda line: None)  # runs only the stages the tiny demo has not
        again = run_demo(cfg, log=lambda line: None)
        assert all(r.reused for r in again.records) and again.report_md.is_file()
        return
    cfg = compose(primary, overrides, check_types=True)  # the entry points' start-up checks
    if primary == "train":
        result = detector_checkpoint if name == "detector_smoke" else run_training(cfg)
        assert result.best.is_file() and result.weights.is_file()
        return
    summary = importlib.import_module(f"vitacman.eval.{cfg.eval.name}").run_eval(cfg, tmp_path)
    results = json.loads((tmp_path / "results.json").read_text())
    assert results and summary and (tmp_path / "table.md").is_file()


def test_a_model_with_the_wrong_datamodule_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="datamodule=coco"):
        run_training(compose("train", ["model=detector", f"paths.run_dir={tmp_path}"]))
    with pytest.raises(ValueError, match="point clouds"):
        run_training(compose("train", ["datamodule=coco", f"paths.run_dir={tmp_path}"]))


def test_rollouts_real_runs_its_chain_on_a_few_real_objects(partnet_public_dir, renderer,
                                                             tmp_path):
    """experiment=rollouts_real (table_direction_real's chain with detector_real's detector) at
    the tiny demo's sizes on one real object of each split and category of two training and
    two held-out categories plus the extra ones: the objects indexed in place with their
    hierarchy's handles, rendered, the detector trained and scored on the held-out views, three
    nets trained, the estimators chosen on val, the held-out table on the held-out categories
    only and the extra categories' own table, then one front of each rolled out, from the
    simulator's masks and end to end from the detector's."""
    from omegaconf import OmegaConf
    from tests.conftest import tiny_demo_config

    from vitacman.demo import run_demo

    cfg = tiny_demo_config(tmp_path, ["experiment=rollouts_real", "demo.partnet.dir=null",
                                      f"demo.assets.partnet_dir={partnet_public_dir}",
                                      "demo.rollout.shards=1"], check_types=True)
    tiny_render = ["dataset=smoke", "dataset.views_per_object=1", "dataset.n_shards=1",
                   "dataset.max_points=2048", "render.width=160", "render.height=120",
                   "dataset.max_objects_per_split_category=1"]
    for key, value in {
        "demo.assets.overrides": ["assets.categories=[microwave,storage_furniture,dishwasher,"
                                  "table]"],
        "demo.dataset.overrides": [*cfg.demo.dataset.overrides,
                                   "dataset.max_objects_per_split_category=1"],
        "demo.direction.overrides": ["eval.progress=false", "eval.categories=[dishwasher,table]"],
        "demo.direction_extra.overrides": ["eval.progress=false"],
        "demo.detector.dataset_overrides": [
            *tiny_render, "dataset.coco_movable=[hinge_door,slider_drawer,hinge_lid,slider_lid]"],
        "demo.detector.overrides": [*TRAIN, *DETECTOR],
        "demo.detector.eval_overrides": ["eval.progress=false",
                                         "eval.categories=[dishwasher,table]"],
        "demo.rollout.overrides": [*cfg.demo.rollout.overrides, "eval.fronts_only=true",
                                   "eval.categories=[dishwasher,table]"],
    }.items():
        OmegaConf.update(cfg, key, value, merge=False)
    result = run_demo(cfg, log=lambda line: None)
    names = [r.name for r in result.records]
    assert names[:5] == ["assets", "detector_dataset", "train_detector", "detection_val",
                         "detection"]
    assert "direction_extra" in names and "partnet_direction" not in names
    index = json.loads((tmp_path / "assets" / "index.json").read_text())
    objects = index["objects"] if isinstance(index, dict) else index
    assert any(o["model"]["handle_source"] == "partnet_hierarchy" for o in objects)
    manifest = json.loads((tmp_path / "dataset" / "manifest.json").read_text())
    extra = {"box", "kitchen_pot"}
    assert extra <= set(manifest["counts"]["by_split_category"]["test"])
    for stage, wanted in (("direction", {"dishwasher", "table"}), ("direction_extra", extra)):
        with open(tmp_path / stage / "per_sample.csv", newline="") as f:
            categories = {row["category"] for row in csv.DictReader(f)}
        assert categories and categories <= wanted, (stage, categories)
    report = result.report_md.read_text()
    assert "extra categories (box, kitchen_pot)" in report
    # the detector's movable class: fronts only (no knob, button or tray instance)
    coco = json.loads((tmp_path / "detector_dataset" / "coco" / "test" / "annotations.json")
                      .read_text())
    assert coco["annotations"] and {a["attributes"]["semantic"] for a in coco["annotations"]} \
        <= {"hinge_door", "slider_drawer", "hinge_lid", "slider_lid"}
    detection = json.loads((tmp_path / "detection" / "results.json").read_text())
    assert detection["categories"] == ["dishwasher", "table"]
    assert set(detection["bbox_by_object_category"]) <= {"dishwasher", "table"}
    for stage, wanted in (("rollouts_real", {"dishwasher", "table"}),
                          ("rollouts_real_extra", extra)):
        with open(tmp_path / stage / "per_rollout.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        assert rows and {r["category"] for r in rows} <= wanted, stage
        e2e = [r for r in rows if r["method"] == "e2e:vitacman"]
        assert e2e and all(r["link"] or r["success"] == "True" for r in e2e)
        assert {r["part"] for r in e2e} == {r["part"] for r in rows}
