"""vitacman-assets end to end: the composed config, the library function, the index, resuming."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from vitacman.assets import CATEGORIES, AssetError, load_object
from vitacman.assets.catalog import build_catalog
from vitacman.assets.index import read_index
from vitacman.config import compose

from .helpers import FIXTURE_ID, copy_text_files


def run_catalog(out, *overrides):
    cfg = compose("assets", [f"assets.output_dir={out}", "assets.progress=false", *overrides])
    as_dict = OmegaConf.to_container
    return build_catalog(
        as_dict(cfg.assets, resolve=True), as_dict(cfg.split, resolve=True), cfg.seed
    )


def tree(folder):
    return {
        p: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(folder.rglob("*")) if p.is_file()
    }


def test_default_output_under_data_dir_per_seed():
    cfg = compose("assets", ["seed=3"])
    assert cfg.assets.output_dir == f"{cfg.paths.data_dir}/assets/procedural/seed_3"
    assert cfg.assets.per_category == 4 and list(cfg.assets.categories) == list(CATEGORIES)


def test_one_object_per_category_and_its_index(tmp_path):
    result = run_catalog(tmp_path, "assets.per_category=1", "seed=5")
    assert (
        result.index_json == tmp_path / "index.json" and result.index_csv == tmp_path / "index.csv"
    )
    rows = list(csv.DictReader(result.index_csv.open()))
    assert [r["object_id"] for r in rows] == [f"{c}_0000" for c in CATEGORIES]
    expected = {
        "microwave": "train",
        "refrigerator": "train",
        "storage_furniture": "train",
        "trash_can": "train",
        "dishwasher": "test",
        "door": "test",
        "oven": "test",
        "table": "test",
    }
    assert {r["category"]: r["split"] for r in rows} == expected
    for row, entry in zip(rows, read_index(result.index_json), strict=True):
        model = load_object(tmp_path / row["folder"])
        assert entry.model == model and entry.split == row["split"]
        assert int(row["num_movable_parts"]) == len(model.movable_parts) >= 1
        assert row["joint_types"] == ";".join(model.joint_types)
    assert result.counts["door"] == {"test": 1}


def test_resumes_without_rewriting_and_refuses_other_settings(tmp_path):
    run_catalog(tmp_path / "a", "assets.per_category=1", "assets.categories=[oven,door]")
    before = tree(tmp_path / "a" / "oven_0000")
    partial = tmp_path / "a" / ".oven_0001.partial"
    partial.mkdir()
    (partial / "junk").write_text("interrupted")
    run_catalog(tmp_path / "a", "assets.per_category=2", "assets.categories=[oven,door]")
    assert tree(tmp_path / "a" / "oven_0000") == before  # kept, not rewritten
    assert not partial.exists()
    run_catalog(tmp_path / "b", "assets.per_category=2", "assets.categories=[oven]")
    for a, b in zip(
        tree(tmp_path / "a" / "oven_0001").items(),
        tree(tmp_path / "b" / "oven_0001").items(),
        strict=True,
    ):
        assert (
            a[0].relative_to(tmp_path / "a") == b[0].relative_to(tmp_path / "b")
            and a[1][0] == b[1][0]
        )
    with pytest.raises(AssetError, match="generated with other settings"):
        run_catalog(
            tmp_path / "a",
            "assets.per_category=1",
            "assets.categories=[oven]",
            "assets.generator.oven.width=[0.6,0.62]",
        )
    with pytest.raises(AssetError, match="generated with other settings"):
        run_catalog(tmp_path / "a", "assets.per_category=1", "assets.categories=[oven]", "seed=1")


def test_index_of_partnet_mobility_folders(fixture_folder, tmp_path):
    root = tmp_path / "partnet"
    root.mkdir()
    (root / FIXTURE_ID).symlink_to(fixture_folder, target_is_directory=True)
    chair = copy_text_files(fixture_folder, root / "99999")
    (chair / "meta.json").write_text('{"model_cat": "Chair"}')
    result = run_catalog(
        tmp_path / "out",
        "assets.source=partnet_mobility",
        f"assets.partnet_dir={root}",
        "split=random",
    )
    entry, chair = read_index(result.index_json)
    assert entry.model.object_id == FIXTURE_ID and entry.model.category == "storage_furniture"
    assert entry.model.urdf_path.endswith("mobility_annotation_gapartnet.urdf")
    # a category outside the eight: indexed as an extra, held-out category
    assert (chair.model.category, chair.model.extra, chair.split) == ("chair", True, "test")
    assert result.skipped == [] and result.counts["chair"] == {"test": 1}
    result = run_catalog(tmp_path / "out1", "assets.source=partnet_mobility",
                         f"assets.partnet_dir={root}", "split=random",
                         "assets.extra_categories=false")
    assert [e.model.object_id for e in read_index(result.index_json)] == [FIXTURE_ID]
    assert len(result.skipped) == 1 and result.skipped[0].startswith(
        "99999: unknown model_cat 'Chair'"
    )
    broken = copy_text_files(fixture_folder, root / "88888")
    (broken / "mobility_annotation_gapartnet.urdf").write_text("<robot><link")  # cut short
    result = run_catalog(tmp_path / "out2", "assets.source=partnet_mobility",
                         f"assets.partnet_dir={root}", "split=random")
    assert [e.model.object_id for e in read_index(result.index_json)] == [FIXTURE_ID, "99999"]
    assert any(s.startswith("88888: unreadable:") and "urdf" in s for s in result.skipped)
    with pytest.raises(AssetError, match="mobility_annotation_gapartnet.urdf"):
        run_catalog(tmp_path / "out3", "assets.source=partnet_mobility",
                    f"assets.partnet_dir={root}", "split=random", "assets.strict=true")


def test_bad_catalog_settings(tmp_path):
    with pytest.raises(ValueError, match="unknown \\['chair'\\]"):
        run_catalog(tmp_path, "assets.categories=[chair]")
    with pytest.raises(ValueError, match="assets.source"):
        run_catalog(tmp_path, "assets.source=shapenet")
    with pytest.raises(AssetError, match="PartNet-Mobility folder not found"):
        run_catalog(
            tmp_path, "assets.source=partnet_mobility", f"assets.partnet_dir={tmp_path / 'none'}"
        )


def console(*args, timeout=120):
    return subprocess.run(
        [str(Path(sys.executable).parent / "vitacman-assets"), *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_console_entry_point(tmp_path):
    done = console(
        "assets.per_category=1",
        "assets.categories=[trash_can]",
        f"assets.output_dir={tmp_path / 'objects'}",
        f"paths.output_dir={tmp_path / 'runs'}",
        "assets.progress=false",
    )
    assert done.returncode == 0, done.stderr
    assert f"1 objects in {tmp_path / 'objects'}" in done.stdout
    assert str(tmp_path / "objects" / "index.json") in done.stdout
    assert (tmp_path / "objects" / "trash_can_0000" / "mobility.urdf").is_file()


def test_console_entry_point_reports_bad_input_without_a_traceback(tmp_path):
    done = console(
        "assets.source=partnet_mobility",
        f"assets.partnet_dir={tmp_path / 'none'}",
        f"assets.output_dir={tmp_path / 'out'}",
        f"paths.output_dir={tmp_path / 'runs'}",
    )
    assert done.returncode == 1
    assert f"vitacman-assets: {tmp_path / 'none'}: PartNet-Mobility folder not found" in done.stderr
    assert "Traceback" not in done.stderr + done.stdout
