"""The dataset builder end to end on a tiny procedural index: shards, COCO, manifest, resume."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from vitacman.assets.catalog import build_catalog, procedural_catalog
from vitacman.config import compose
from vitacman.data import ShardReader, ViewDataset, read_manifest
from vitacman.data.builder import (
    BuildSettings,
    build_config,
    camera_settings,
    run_build,
    settings_from_config,
    shard_paths,
    views_per_object,
)


@pytest.fixture(scope="module")
def asset_index(tmp_path_factory, renderer) -> Path:
    """Two procedural objects, a training and a held-out category; rendering must work."""
    out = tmp_path_factory.mktemp("assets")
    return Path(procedural_catalog(out, ["microwave", "door"]).index_json)


def tiny(index: Path, root: Path, **overrides):
    overrides = {"n_shards": 2, "views_per_object": 2, "max_points": 2048,
                 "min_visible_points": 50, **overrides}
    return build_config(index, root, "render.width=160", "render.height=120",
                        *(f"dataset.{k}={v}" for k, v in overrides.items()))


def test_tiny_build_writes_shards_coco_and_manifest(asset_index, tmp_path):
    from pycocotools.coco import COCO

    dataset, render = tiny(asset_index, tmp_path)
    manifest = run_build(dataset, render, seed=0, shard=None, progress=False)
    assert manifest["counts"]["total"] == 4 and not manifest["failures"]
    assert manifest["counts"]["by_split"]["test"] == 2  # the door is held out
    assert read_manifest(tmp_path / "manifest.json")["counts"] == manifest["counts"]
    ids = []
    for shard in manifest["shards"]:
        with ShardReader(tmp_path / shard["path"]) as reader:
            for i in range(len(reader)):
                sample = reader[i]
                ids.append(sample["sample_id"])
                assert sample["points"].shape[0] <= 2048 and sample["flows"].shape[1:] == (
                    sample["points"].shape[0], 3)
                assert sample["rgb"].shape == (120, 160, 3)
    assert sorted(ids) == sorted(s["sample_id"] for s in manifest["samples"])
    for split, n in manifest["counts"]["by_split"].items():
        if n:
            coco = COCO(str(tmp_path / "coco" / split / "annotations.json"))
            assert len(coco.getImgIds()) == n
            assert {c["name"] for c in coco.loadCats(coco.getCatIds())} == {"holdable", "movable"}
            for image in coco.loadImgs(coco.getImgIds()):
                assert (tmp_path / "coco" / split / "images" / image["file_name"]).exists()


def test_same_config_gives_the_same_samples(asset_index, tmp_path):
    """Another shard layout, or a build of the test split alone, renders the same views."""
    dataset_a, render = tiny(asset_index, tmp_path / "a", n_shards=1)
    dataset_b, _ = tiny(asset_index, tmp_path / "b", n_shards=2)
    dataset_c, _ = tiny(asset_index, tmp_path / "c", n_shards=1, splits="[test]")
    for dataset in (dataset_a, dataset_b, dataset_c):
        run_build(dataset, render, seed=0, shard=None, progress=False)
    a, b, c = ({s["sample_id"]: s for s in ViewDataset(tmp_path / name / "manifest.json")}
               for name in "abc")
    assert sorted(b) == sorted(a) and c and set(c) < set(a)
    assert {s["split"] for s in c.values()} == {"test"}
    for sample_id, s in [*b.items(), *c.items()]:
        np.testing.assert_array_equal(s["points"], a[sample_id]["points"])
        np.testing.assert_array_equal(s["flows"], a[sample_id]["flows"])


def test_interrupted_build_resumes_without_duplicates(asset_index, tmp_path, monkeypatch):
    dataset, render = tiny(asset_index, tmp_path)
    assert run_build(dataset, render, seed=0, shard=0, progress=False) is None  # shard 1 missing
    done = shard_paths(tmp_path, 0)[0].stat().st_mtime_ns

    from vitacman.data import builder

    real = builder._render_object

    def killed(*args, **kwargs):
        raise KeyboardInterrupt  # the job is stopped while rendering shard 1

    monkeypatch.setattr(builder, "_render_object", killed)
    with pytest.raises(KeyboardInterrupt):
        run_build(dataset, render, seed=0, shard=1, progress=False)
    assert not shard_paths(tmp_path, 1)[0].exists() and not shard_paths(tmp_path, 1)[1].exists()
    assert not list((tmp_path / "shards").glob("*.tmp*"))  # nothing half-written is left

    monkeypatch.setattr(builder, "_render_object", real)
    manifest = run_build(dataset, render, seed=0, shard=None, progress=False)
    assert shard_paths(tmp_path, 0)[0].stat().st_mtime_ns == done  # the finished shard is kept
    ids = [s["sample_id"] for s in manifest["samples"]]
    assert len(ids) == len(set(ids)) == 4


def test_a_finished_shard_of_other_settings_is_refused_not_reused(asset_index, tmp_path):
    """Resuming into a root rendered with other settings would mix two datasets: refused."""
    dataset, render = tiny(asset_index, tmp_path)
    run_build(dataset, render, seed=0, shard=None, progress=False)
    assert run_build(dataset, render, seed=0, shard=None, progress=False)  # same: reused
    for changed, seed in (({**dataset, "views_per_object": 3}, 0), (dataset, 1)):
        with pytest.raises(ValueError, match="rendered with other settings"):
            run_build(changed, render, seed=seed, shard=None, progress=False)


def test_broken_object_fails_the_build_unless_allowed(asset_index, tmp_path):
    index = json.loads(asset_index.read_text())
    broken_root = tmp_path / "assets"
    shutil.copytree(asset_index.parent, broken_root)
    victim = index["objects"][0]["model"]["object_id"]
    urdf = broken_root / Path(index["objects"][0]["model"]["urdf_path"])
    urdf.write_text("<robot name='broken'><link name='base'/>")  # truncated, malformed XML
    dataset, render = tiny(broken_root / asset_index.name, tmp_path / "out")
    with pytest.raises(ValueError, match=rf"1 object\(s\) failed to render: {victim}: .*"
                                         r"allow_failed_objects=true"):
        run_build(dataset, render, seed=0, shard=None, progress=False)
    assert read_manifest(tmp_path / "out" / "manifest.json")["failures"][0]["object_id"] == victim
    manifest = run_build({**dataset, "allow_failed_objects": True}, render, seed=0, shard=None,
                         progress=False)
    assert [f["object_id"] for f in manifest["failures"]] == [victim]
    assert manifest["counts"]["total"] == 2  # the other object's views are all there
    assert all(s["object_id"] != victim for s in manifest["samples"])


@pytest.mark.slow
def test_parallel_shards_with_joblib_then_merge(asset_index, tmp_path):
    root = tmp_path / "ds"
    cmd = [str(Path(sys.executable).parent / "vitacman-build"), "-m", "shard=0,1",
           "hydra/launcher=joblib", f"paths.output_dir={tmp_path / 'out'}",
           f"dataset.root={root}", f"dataset.assets_index={asset_index}",
           "dataset.views_per_object=2", "dataset.max_points=2048", "render.width=160",
           "render.height=120", "dataset.min_visible_points=50", "progress=false"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    manifest = read_manifest(root / "manifest.json")
    assert manifest["counts"]["total"] == 4 and len(manifest["shards"]) == 2


def test_partnet_mobility_object_builds_with_handles_labelled(partnet_dir, tmp_path, renderer):
    from pycocotools.coco import COCO

    cfg = compose("assets", ["assets.source=partnet_mobility",
                             f"assets.partnet_dir={partnet_dir.parent}",
                             f"assets.output_dir={tmp_path / 'assets'}", "assets.progress=false"])
    index = build_catalog(OmegaConf.to_container(cfg.assets, resolve=True),
                          OmegaConf.to_container(cfg.split, resolve=True), 0).index_json
    dataset, render = tiny(Path(index), tmp_path / "ds", n_shards=1, views_per_object=3)
    manifest = run_build(dataset, render, seed=0, shard=None, progress=False)
    assert manifest["counts"]["by_category"] == {"storage_furniture": 3}
    split = manifest["samples"][0]["split"]
    coco = COCO(str(tmp_path / "ds" / "coco" / split / "annotations.json"))
    names = [coco.loadCats(a["category_id"])[0]["name"] for a in coco.loadAnns(coco.getAnnIds())]
    assert names.count("holdable") >= 2 and names.count("movable") >= 2


def test_split_cameras_change_that_splits_views_only(asset_index, tmp_path):
    """Wider training cameras, and fewer of them, move the training views; the held-out views
    stay the same samples."""
    dataset, render = tiny(asset_index, tmp_path / "a", n_shards=1)
    wide, _ = tiny(asset_index, tmp_path / "b", n_shards=1, split_cameras=(
        "{train:{azimuth_deg:[70,80],elevation_deg:[50,60],views_per_object:1}}"))
    assert wide["split_cameras"] == {"train": {"azimuth_deg": [70, 80],
                                               "elevation_deg": [50, 60], "views_per_object": 1}}
    for config in (dataset, wide):
        run_build(config, render, seed=0, shard=None, progress=False)
    a, b = ({s["sample_id"]: s for s in ViewDataset(tmp_path / name / "manifest.json")}
            for name in "ab")
    assert {s["split"] for s in a.values()} == {"train", "test"}
    held_out = sorted(i for i, s in a.items() if s["split"] == "test")
    assert sorted(i for i, s in b.items() if s["split"] == "test") == held_out
    assert any(s["split"] == "train" for s in b.values())  # one view per training object
    assert all(i.endswith("/v000") for i, s in b.items() if s["split"] == "train")
    for sample_id, s in b.items():
        if s["split"] == "test":
            np.testing.assert_array_equal(s["qpos"], a[sample_id]["qpos"])
            np.testing.assert_array_equal(s["T_world_cam"], a[sample_id]["T_world_cam"])
            np.testing.assert_array_equal(s["points"], a[sample_id]["points"])
        else:  # the optical axis (camera z, in the world) looks down 50-60 deg less jitter
            down = np.degrees(np.arcsin(-s["T_world_cam"][2, 2]))
            assert 40 < down < 70, down
            assert not np.allclose(s["T_world_cam"], a[sample_id]["T_world_cam"])


@pytest.mark.parametrize("split_cameras, message", [
    ({"training": {"azimuth_deg": [0, 1]}}, "unknown split"),
    ({"train": {"azimuth": [0, 1]}}, "unknown keys"),
    ({"train": {"elevation_deg": [40, 10]}}, "low <= high"),
    ({"val": {"distance": 1.5}}, "low <= high"),
    ({"train": {"views_per_object": 0}}, "positive integer"),
    ({"train": {"views_per_object": 2.5}}, "positive integer"),
])
def test_bad_split_cameras_are_refused(split_cameras, message, tmp_path):
    dataset, render = build_config(tmp_path / "index.json", tmp_path / "dataset")
    with pytest.raises(ValueError, match=message):
        settings_from_config({**dataset, "split_cameras": split_cameras}, render)


def test_split_cameras_replace_only_the_keys_given():
    settings = BuildSettings(split_cameras={"train": {"azimuth_deg": [-80, 80]}})
    assert camera_settings(settings, "train") == {
        "azimuth_deg": (-80, 80), "elevation_deg": (5.0, 45.0), "distance": (1.1, 1.8),
        "lookat_jitter": 0.05}
    assert camera_settings(settings, "val")["azimuth_deg"] == (-60.0, 60.0)


def test_split_views_per_object_replace_the_builds():
    settings = BuildSettings(views_per_object=20, split_cameras={"train": {"views_per_object": 10}})
    assert views_per_object(settings, "train") == 10 and views_per_object(settings, "val") == 20
    assert "views_per_object" not in camera_settings(settings, "train")
