"""Stage caching: a finished stage is reused under the same key and rerun otherwise."""

import json

import pytest

from vitacman.demo.stages import DONE, PENDING, Stage, StageFailed, run_stage, stage_key


def door_assets(root, extra=()):
    """The cheapest real entry point: one procedural door."""
    return Stage("assets", "assets",
                 ("assets.categories=[door]", "assets.per_category=1",
                  f"assets.output_dir={root / 'assets'}", *extra),
                 ("index.json",))


def chain_overrides(root, entry_point, *overrides):
    """{stage name: overrides} of vitacman-demo's chain for one entry point, seed 0."""
    from omegaconf import OmegaConf

    from vitacman.config import compose
    from vitacman.demo.pipeline import demo_stages

    cfg = compose("demo", [*overrides, f"demo.root={root}"])
    stages = demo_stages(OmegaConf.to_container(cfg.demo, resolve=True), 0)
    return {s.name: s.overrides for s in stages if s.entry_point == entry_point}


def test_stage_runs_once_then_is_reused_until_its_key_changes(tmp_path):
    logs = []
    stage = door_assets(tmp_path)
    first = run_stage(stage, tmp_path, {}, log=logs.append)
    assert not first.reused and first.outputs["index.json"].is_file()
    done = json.loads((tmp_path / "assets" / DONE).read_text())
    assert done["key"] == first.key and done["seconds"] == pytest.approx(first.seconds)
    assert not (tmp_path / "assets" / PENDING).exists()
    assert first.command.startswith("vitacman-assets 'assets.categories=[door]' ")  # shell-quoted

    again = run_stage(stage, tmp_path, {}, log=logs.append)
    assert again.reused and again.key == first.key and again.seconds == first.seconds
    assert any(line.strip().startswith("reused") for line in logs)

    forced = run_stage(stage, tmp_path, {}, force=True)
    assert not forced.reused

    # an upstream stage that changed invalidates this one
    downstream = Stage("assets", "assets", stage.overrides, stage.outputs, after=("up",))
    assert stage_key(downstream, {"up": "a"}) != stage_key(downstream, {"up": "b"})
    (tmp_path / "assets" / "stale.txt").write_text("from the old config")
    changed = run_stage(door_assets(tmp_path, ("seed=1",)), tmp_path, {})
    assert not changed.reused and changed.key != first.key
    assert not (tmp_path / "assets" / "stale.txt").exists()  # a new key starts from empty


def test_failed_or_incomplete_stages_raise_and_are_not_marked_done(tmp_path):
    bad = Stage("assets", "assets", ("assets.categories=[no_such_category]",
                                     f"assets.output_dir={tmp_path / 'assets'}"), ("index.json",))
    with pytest.raises(StageFailed, match="failed"):
        run_stage(bad, tmp_path, {})
    assert not (tmp_path / "assets" / DONE).exists()
    assert (tmp_path / "assets" / PENDING).exists()

    incomplete = Stage("assets", "assets", door_assets(tmp_path).overrides,
                       ("index.json", "never_written.txt"))
    with pytest.raises(StageFailed, match="never_written"):
        run_stage(incomplete, tmp_path, {})
    assert not (tmp_path / "assets" / DONE).exists()


def test_a_quiet_stage_logs_to_its_folder_and_shows_the_tail_when_it_fails(tmp_path):
    logs = []
    done = run_stage(door_assets(tmp_path), tmp_path, {}, log=logs.append, quiet=True)
    log = (done.folder / "stage.log").read_text()
    assert "vitacman-assets: 1 objects" in log and any("stage.log" in line for line in logs)
    bad = Stage("assets", "assets", ("assets.categories=[no_such_category]",
                                     f"assets.output_dir={tmp_path / 'bad'}"), ("index.json",))
    with pytest.raises(StageFailed, match="no_such_category") as err:
        run_stage(bad, tmp_path, {}, quiet=True)
    assert "failed (exit 1)" in str(err.value)


def test_rollouts_cpu_shards_its_rollouts_and_adds_the_gravity_off_and_partnet_stages(tmp_path):
    """experiment=rollouts_cpu: the table_direction_cpu stages, then a two-shard multirun of
    rollouts (merged by the sweep callback), the same with gravity off, and the PartNet
    objects' rollouts where their folder exists."""
    from vitacman.config import compose
    from vitacman.demo.pipeline import demo_stages, rollout_stage_names

    (tmp_path / "partnet").mkdir()
    cfg = compose("demo", ["experiment=rollouts_cpu", f"demo.root={tmp_path}",
                           f"demo.partnet.dir={tmp_path / 'partnet'}"])
    from omegaconf import OmegaConf

    stages = demo_stages(OmegaConf.to_container(cfg.demo, resolve=True), 0)
    names = [s.name for s in stages]
    assert names[:9] == ["assets", "dataset", "train_flownet", "train_flownet_no_normal",
                         "train_flowbot3d", "select_vitacman", "select_no_normal",
                         "direction_val", "direction"]
    assert rollout_stage_names(stages) == ["rollouts_cpu", "rollouts_cpu_no_gravity",
                                           "rollouts_cpu_linear_spring",
                                           "partnet_rollouts_cpu"]
    by = {s.name: s for s in stages}
    for name in ("rollouts_cpu", "rollouts_cpu_no_gravity"):
        stage = by[name]
        assert stage.multirun and "eval.shard=range(2)" in stage.overrides
        assert "eval.num_shards=2" in stage.overrides and "eval.split=test" in stage.overrides
        assert "eval.max_parts=null" in stage.overrides
        assert any(o.startswith("eval.methods.vitacman.checkpoint=") for o in stage.overrides)
    assert "eval.control.physics.gravity=false" in by["rollouts_cpu_no_gravity"].overrides
    assert "eval.control.physics.gravity=false" not in by["rollouts_cpu"].overrides
    partnet = by["partnet_rollouts_cpu"]
    assert not partnet.multirun and "eval.split=null" in partnet.overrides
    assert f"eval.assets_index={tmp_path / 'partnet_assets' / 'index.json'}" in partnet.overrides
    assert "rollout" not in names  # the small table_direction_cpu rollout is not rerun here


def test_model_overrides_reach_only_their_model_training(tmp_path):
    """demo.train.model_overrides: a lever on one net leaves the other trainings' stages (and
    so their cached folders) as they were."""
    def trainings(*overrides):
        return chain_overrides(tmp_path, "train", "experiment=table_direction_cpu", *overrides)

    plain = trainings()
    noise = "datamodule.augment.normal_sigma=0.1"
    lever = trainings(f'+demo.train.model_overrides.flownet=["{noise}"]')
    assert lever["train_flownet"] == (*plain["train_flownet"], noise)
    for name in ("train_flownet_no_normal", "train_flowbot3d"):
        assert lever[name] == plain[name]


def test_the_recipe_averages_every_nets_flow_over_eight_deals(tmp_path):
    """experiment=table_direction_cpu: every eval stage gives each learned method passes=8
    (the demo's default is one deal)."""
    def evals(*overrides):
        return chain_overrides(tmp_path, "eval", *overrides)

    recipe = evals("experiment=table_direction_cpu")
    assert {"select_vitacman", "select_no_normal", "direction", "rollout"} <= set(recipe)
    for name, overrides in recipe.items():
        passes = {o for o in overrides if ".passes=" in o}
        searched = {"select_vitacman": ["vitacman"], "select_no_normal": ["no_normal"]}
        methods = searched.get(name, ["vitacman", "no_normal", "flowbot3d"])
        assert passes == {f"eval.methods.{m}.passes=8" for m in methods}, name
    assert "eval.methods.vitacman.passes=1" in evals()["direction"]


def test_nets_above_one_train_an_ensemble_per_model_and_every_method_gets_its_list(tmp_path):
    """demo.train.nets=2: a second training stage per model with its own seed (the first one
    unchanged, so its cached folder is reused), and every eval stage hands each learned method
    both nets' checkpoints as one list."""
    one = chain_overrides(tmp_path, "train", "experiment=table_direction_cpu")
    two = chain_overrides(tmp_path, "train", "experiment=table_direction_cpu",
                          "demo.train.nets=2")
    models = ("flownet", "flownet_no_normal", "flowbot3d")
    assert set(two) == {f"train_{m}{s}" for m in models for s in ("", "_1")}
    for model in models:
        assert two[f"train_{model}"] == one[f"train_{model}"]
        assert two[f"train_{model}_1"] == ("seed=1000", *one[f"train_{model}"][1:])
    evals = chain_overrides(tmp_path, "eval", "experiment=table_direction_cpu",
                            "demo.train.nets=2")
    ckpt = "{}/checkpoints/best.ckpt".format
    assert (f"eval.methods.vitacman.checkpoint=[{ckpt(tmp_path / 'train_flownet')},"
            f"{ckpt(tmp_path / 'train_flownet_1')}]") in evals["direction"]
    assert {o for o in evals["select_no_normal"] if ".checkpoint=" in o} == {
        f"eval.methods.no_normal.checkpoint=[{ckpt(tmp_path / 'train_flownet_no_normal')},"
        f"{ckpt(tmp_path / 'train_flownet_no_normal_1')}]"}
    with pytest.raises(ValueError, match="nets must be at least 1"):
        chain_overrides(tmp_path, "train", "demo.train.nets=0")
    # a count per model: the others keep one net and their single checkpoint
    mixed = chain_overrides(tmp_path, "eval", "experiment=table_direction_cpu",
                            "demo.train.nets={flownet:2}")["direction"]
    assert f"eval.methods.flowbot3d.checkpoint={ckpt(tmp_path / 'train_flowbot3d')}" in mixed
    assert any(o.startswith("eval.methods.vitacman.checkpoint=[") for o in mixed)


def test_until_names_a_stage_of_the_chain_or_nothing_runs(tmp_path):
    from vitacman.config import compose
    from vitacman.demo import run_demo

    cfg = compose("demo", ["demo.until=select_ours", f"demo.root={tmp_path}"])
    with pytest.raises(ValueError, match="no stage 'select_ours'.*'select_vitacman'"):
        run_demo(cfg, log=lambda line: None)
    assert not any(tmp_path.iterdir())  # the check comes before the first stage


def test_a_killed_training_goes_on_from_its_last_checkpoint(tmp_path):
    """What a kill after a training's first epoch leaves (its pending record, its last.ckpt,
    no stage.json) makes the next run go on from that checkpoint: it trains the second epoch
    only, and the report's metrics join both runs' logs."""
    import csv

    import torch
    from tests.models.conftest import write_synthetic_dataset

    from vitacman.demo.report import read_metrics

    write_synthetic_dataset(tmp_path / "data", n_train=8, n_val=2)
    common = ("experiment=flownet_smoke", "model=flownet",
              f"datamodule.dataset={tmp_path / 'data'}", "logger=csv", "datamodule.num_points=512",
              "datamodule.batch_size=4", "model.metrics.angle_samples=4", "trainer.max_time=null",
              "+trainer.enable_progress_bar=false", "+trainer.enable_model_summary=false")
    one, two = (Stage("train_flownet", "train", (*common, f"trainer.max_epochs={n}"),
                      ("checkpoints/best.ckpt",)) for n in (1, 2))
    run_stage(one, tmp_path / "runs", {}, log=lambda line: None, quiet=True)
    folder = tmp_path / "runs" / "train_flownet"
    (folder / DONE).unlink()  # `two` killed after its first epoch
    (folder / PENDING).write_text(json.dumps({"key": stage_key(two, {}), "command": ""}))

    record = run_stage(two, tmp_path / "runs", {}, log=lambda line: None, quiet=True)
    last = folder / "checkpoints" / "last.ckpt"
    assert f"ckpt_path={last}" in record.command and not record.reused
    with (folder / "csv" / "version_1" / "metrics.csv").open() as f:
        assert {float(r["epoch"]) for r in csv.DictReader(f)} == {1.0}  # epoch 0 not redone
    assert torch.load(last, map_location="cpu", weights_only=True)["epoch"] == 1
    assert [r["epoch"] for r in read_metrics(folder) if "val/loss" in r] == [0.0, 1.0]


def test_table_direction_real_indexes_real_objects_and_scores_extra_categories_apart(tmp_path):
    """experiment=table_direction_real: the assets stage indexes PartNet-Mobility folders in
    place, 30 views a training object, the held-out table on the paper's four held-out
    categories, the extra categories in a stage of their own, no rollout stage."""
    chain = {}
    for entry_point in ("assets", "build", "eval"):
        chain.update(chain_overrides(tmp_path, entry_point, "experiment=table_direction_real",
                                     f"demo.assets.partnet_dir={tmp_path}"))
    assert "assets.source=partnet_mobility" in chain["assets"]
    assert f"assets.partnet_dir={tmp_path}" in chain["assets"]
    assert not any(o.startswith("assets.per_category") for o in chain["assets"])
    assert "dataset.split_cameras={train: {views_per_object: 30}}" in chain["dataset"]
    assert "eval.categories=[dishwasher,door,oven,table]" in chain["direction"]
    assert "eval.categories=[box,kitchen_pot]" in chain["direction_extra"]
    for name in ("direction", "direction_extra"):  # the same nets and val-chosen settings
        assert any(o.startswith("eval.hparams_from=") for o in chain[name])
    assert not any(name.startswith("rollout") for name in chain)
    assert "direction_val" not in chain  # its protocol has no val table


def test_the_procedural_chain_has_no_extra_stage_and_a_bad_source_is_a_clear_error(tmp_path):
    from vitacman.demo.pipeline import assets_stage

    names = chain_overrides(tmp_path, "eval", "experiment=table_direction_cpu")
    assert "direction_extra" not in names and "rollout" in names
    with pytest.raises(ValueError, match="procedural or partnet_mobility"):
        assets_stage({"source": "shapenet"}, 0, tmp_path)


@pytest.mark.parametrize("data", ["procedural", "both"])
def test_the_nets_train_on_procedural_objects_or_both_and_are_chosen_and_scored_on_real_ones(
        tmp_path, data):
    """experiment=table_direction_real_<data>: two more stages render table_direction_cpu's
    procedural objects (same seed, same settings) for the trainings only; the val studies and
    the tables stay on the real dataset."""
    from omegaconf import OmegaConf

    from vitacman.config import compose
    from vitacman.demo.pipeline import demo_stages

    cfg = compose("demo", [f"experiment=table_direction_real_{data}", f"demo.root={tmp_path}"])
    stages = {s.name: s for s in demo_stages(OmegaConf.to_container(cfg.demo, resolve=True), 0)}
    cpu = compose("demo", ["experiment=table_direction_cpu", f"demo.root={tmp_path}"])
    cpu_stages = {s.name: s for s in demo_stages(OmegaConf.to_container(cpu.demo, resolve=True),
                                                 0)}
    assert "assets.per_category=10" in stages["procedural_assets"].overrides
    assert "assets/storage_furniture=varied" in stages["procedural_assets"].overrides
    rendered = stages["procedural_dataset"].overrides
    assert all(o in rendered for o in cpu_stages["dataset"].overrides
               if o.startswith(("dataset=", "dataset.views")))
    train = stages["train_flownet"]
    own, procedural = tmp_path / "dataset", tmp_path / "procedural_dataset"
    if data == "procedural":
        assert f"datamodule.dataset={procedural}" in train.overrides
        assert "procedural_dataset" in train.after and "dataset" not in train.after
    else:
        assert f"datamodule.dataset={own}" in train.overrides
        assert f"datamodule.more_datasets=[{procedural}]" in train.overrides
    for name in ("select_vitacman", "direction", "direction_extra"):
        assert f"eval.dataset={own / 'manifest.json'}" in stages[name].overrides
    with pytest.raises(ValueError, match="own, procedural or both"):
        chain_overrides(tmp_path, "train", "experiment=table_direction_real",
                        "demo.train.data=real")


def test_jobs_run_independent_stages_side_by_side_and_dependents_after(tmp_path, monkeypatch):
    """demo.jobs=2: two independent stages start together; a stage that reads one starts only
    once it is done, with the same key as in a chain run one at a time; the thread variables
    are as they were afterwards; a failure is raised once the running stages end."""
    import os
    import time

    from vitacman.demo.pipeline import THREAD_VARIABLES, run_concurrently

    for variable in THREAD_VARIABLES:
        monkeypatch.delenv(variable, raising=False)

    def assets(name, category, after=()):
        return Stage(name, "assets", (f"assets.categories=[{category}]", "assets.per_category=1",
                                      f"assets.output_dir={tmp_path / name}"), ("index.json",),
                     after=after)

    chain = [assets("doors", "door"), assets("tables", "table"),
             assets("more_doors", "door", after=("doors",))]
    logs = []
    records = run_concurrently(chain, tmp_path, 2, False, lambda line: logs.append(
        (time.time(), line)), True)
    assert [r.name for r in records] == ["doors", "tables", "more_doors"]
    started = {line.split("] ", 1)[1]: t for t, line in logs if line.startswith("[")}
    doors_done = (tmp_path / "doors" / DONE).stat().st_mtime
    assert started["tables"] < doors_done <= started["more_doors"] + 1e-3
    assert records[2].key == stage_key(chain[2], {"doors": records[0].key})
    assert not any(v in os.environ for v in THREAD_VARIABLES)
    bad = Stage("bad", "assets", ("assets.categories=[no_such_category]",
                                  f"assets.output_dir={tmp_path / 'bad'}"), ("index.json",))
    with pytest.raises(StageFailed, match="no_such_category"):
        run_concurrently([bad, assets("late", "door", after=("bad",))], tmp_path, 2, False,
                         lambda line: None, True)
    assert not (tmp_path / "late").exists()


def test_a_study_waits_for_its_own_nets_only_and_the_tables_for_every_net(tmp_path):
    """select_<method> reads its own net(s): it starts once they are trained, beside the other
    trainings (two jobs keep both cores busy); the tables read every net and every study."""
    from omegaconf import OmegaConf

    from vitacman.config import compose
    from vitacman.demo.pipeline import demo_stages

    cfg = compose("demo", ["experiment=table_direction_cpu", f"demo.root={tmp_path}",
                           "demo.train.nets={flownet: 2}"])
    stages = {s.name: s for s in demo_stages(OmegaConf.to_container(cfg.demo, resolve=True), 0)}
    assert set(stages["select_vitacman"].after) == {"dataset", "train_flownet",
                                                    "train_flownet_1"}
    assert set(stages["select_no_normal"].after) == {"dataset", "train_flownet_no_normal"}
    trained = {n for n in stages if n.startswith("train_")}
    assert trained | {"select_vitacman", "select_no_normal"} <= set(stages["direction"].after)


def test_the_held_out_table_in_shards_is_one_multirun_stage(tmp_path):
    """demo.direction.shards=2 (table_direction_cpu's): the direction stage runs its two shards
    side by side (a joblib multirun in its folder, merged there into one table); 1 (the demo's
    default): one process."""
    from omegaconf import OmegaConf

    from vitacman.config import compose
    from vitacman.demo.pipeline import demo_stages

    def direction(*overrides):
        cfg = compose("demo", ["experiment=table_direction_cpu", f"demo.root={tmp_path}",
                               *overrides])
        (stage,) = [s for s in demo_stages(OmegaConf.to_container(cfg.demo, resolve=True), 0)
                    if s.name == "direction"]
        return stage

    one, two = direction("demo.direction.shards=1"), direction()
    assert not one.multirun and not any("shard" in o for o in one.overrides)
    assert two.multirun and {"eval.shard=range(2)", "eval.num_shards=2",
                             "hydra/launcher=joblib"} <= set(two.overrides)


def _stages(tmp_path, *overrides):
    from omegaconf import OmegaConf

    from vitacman.config import compose
    from vitacman.demo.pipeline import demo_stages

    cfg = compose("demo", [*overrides, f"demo.root={tmp_path}"])
    demo = OmegaConf.to_container(cfg.demo, resolve=True)
    return demo, demo_stages(demo, 0)


@pytest.mark.parametrize("data", ["own", "procedural", "both"])
def test_detector_real_renders_trains_and_scores_the_detector_before_any_flow_stage(
        tmp_path, data):
    """experiment=detector_real[_<data>]: the detector's own views of the real objects (60 a
    training object, the movable class cut to the fronts), its training on them, on procedural
    objects or on both, and its held-out mAP; `until: detection` stops there."""
    name = "detector_real" + ("" if data == "own" else f"_{data}")
    demo, stages = _stages(tmp_path, f"experiment={name}")
    names = [s.name for s in stages]
    cut = names[:names.index(demo["until"]) + 1]
    expected = ["assets", "detector_dataset",
                *(["detector_procedural_assets", "detector_procedural_dataset"]
                  if data != "own" else []), "train_detector", "detection_val", "detection"]
    assert cut == expected
    by = {s.name: s for s in stages}
    rendered = by["detector_dataset"].overrides
    assert "dataset.split_cameras={train: {views_per_object: 60}}" in rendered
    assert "dataset.coco_movable=[hinge_door,slider_drawer,hinge_lid,slider_lid]" in rendered
    assert "assets.source=partnet_mobility" in by["assets"].overrides
    train = by["train_detector"].overrides
    own, procedural = tmp_path / "detector_dataset", tmp_path / "detector_procedural_dataset"
    assert "experiment=detector_cpu" in train and "trainer.max_epochs=14" in train
    assert "trainer.max_time=00:01:58:00" in train
    if data == "procedural":
        assert f"datamodule.dataset={procedural}" in train
    else:
        assert f"datamodule.dataset={own}" in train
        assert (f"datamodule.more_datasets=[{procedural}]" in train) == (data == "both")
    detection = by["detection"]
    assert f"eval.dataset={own}" in detection.overrides and "eval.split=test" in \
        detection.overrides
    checkpoint = tmp_path / "train_detector" / "checkpoints" / "best.ckpt"
    assert f"eval.checkpoint={checkpoint}" in detection.overrides
    assert set(detection.after) == {"detector_dataset", "train_detector"}
    assert "eval.categories=[dishwasher,door,oven,table]" in detection.overrides
    assert "eval.split=val" in by["detection_val"].overrides  # where levers are decided
    with pytest.raises(ValueError, match="own, procedural or both"):
        _stages(tmp_path, "experiment=detector_real", "demo.detector.data=real")


def test_rollouts_real_rolls_out_the_fronts_end_to_end_with_the_chains_detector(tmp_path):
    """experiment=rollouts_real: the whole table_direction_real chain with detector_real's
    detector; the held-out categories' fronts in a two-shard stage and the extra categories'
    in their own, each part also end to end from the trained detector's masks."""
    from vitacman.demo.pipeline import rollout_stage_names

    _, stages = _stages(tmp_path, "experiment=rollouts_real")
    names = [s.name for s in stages]
    assert {"train_detector", "detection", "train_flownet", "direction"} <= set(names)
    assert rollout_stage_names(stages) == ["rollouts_real", "rollouts_real_extra"]
    by = {s.name: s for s in stages}
    checkpoint = tmp_path / "train_detector" / "checkpoints" / "best.ckpt"
    for name in ("rollouts_real", "rollouts_real_extra"):
        stage = by[name]
        assert stage.multirun and "eval.fronts_only=true" in stage.overrides
        assert "eval.perception.enabled=true" in stage.overrides
        assert f"eval.perception.detector.checkpoint={checkpoint}" in stage.overrides
        assert "train_detector" in stage.after and "select_vitacman" in stage.after
        assert any(o.startswith("eval.hparams_from=") for o in stage.overrides)
    # the extra stage's categories come after (and so replace) the held-out ones
    extra = by["rollouts_real_extra"].overrides
    assert extra.index("eval.categories=[box,kitchen_pot]") > extra.index(
        "eval.categories=[dishwasher,door,oven,table]")
    with pytest.raises(ValueError, match="needs the chain's detector"):
        _stages(tmp_path, "experiment=table_direction_real", "demo.rollout.enabled=true",
                "demo.rollout.end_to_end=true")


def test_the_cpu_recipe_scores_ours_sign_variants_on_val_before_the_held_out_split(tmp_path):
    """experiment=table_direction_cpu: a direction_val stage (val split, the studies' settings,
    Ours' two sign variants) before the held-out stage, which scores the same variants;
    demo.until=direction_val stops there."""
    from omegaconf import OmegaConf

    from vitacman.config import compose
    from vitacman.demo.pipeline import demo_stages

    chain = chain_overrides(tmp_path, "eval", "experiment=table_direction_cpu")
    names = list(chain)
    assert names.index("select_no_normal") < names.index("direction_val") < names.index(
        "direction")
    assert "eval.split=val" in chain["direction_val"]
    for name in ("direction_val", "direction"):
        assert any(o.startswith("eval.hparams_from=") for o in chain[name])
        for variant in ("vitacman_signed", "vitacman_normal_signed"):
            assert f"+method@eval.methods.{variant}={variant}" in chain[name]
    cfg = compose("demo", ["experiment=table_direction_cpu", "demo.until=direction_val",
                           f"demo.root={tmp_path}"])
    assert "direction_val" in [s.name for s in demo_stages(
        OmegaConf.to_container(cfg.demo, resolve=True), 0)]
    assert "direction_val" not in chain_overrides(tmp_path, "eval")  # off by default
