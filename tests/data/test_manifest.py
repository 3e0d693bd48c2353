"""Shard summaries merge into one manifest with the right counts, and bad input is refused."""

import json

import pytest

from vitacman.data import (
    FORMAT_VERSION,
    merge_manifests,
    read_manifest,
    shard_summary,
    write_manifest,
)


def skip(sample_id, reason):
    return {"sample_id": sample_id, "object_id": sample_id.split("/")[0], "reason": reason}


def entry(sample_id, category, split):
    return {"sample_id": sample_id, "object_id": sample_id.split("/")[0], "category": category,
            "split": split}


@pytest.fixture
def summaries():
    return [
        shard_summary(
            shard="shards/shard_0.h5",
            samples=[entry("door_0/v0", "door", "train"), entry("door_0/v1", "door", "train"),
                     entry("oven_0/v0", "oven", "val")],
            skipped=[skip("door_0/v2", "too_few_points"), skip("oven_0/v1", "part_out_of_view")],
            seconds=6.0,
        ),
        shard_summary(shard=None, samples=[],
                      failures=[{"object_id": "bad_0", "error": "bad mesh"}], seconds=0.5),
        shard_summary(
            shard="shards/shard_2.h5",
            samples=[entry("oven_1/v0", "oven", "test")],
            skipped=[skip("oven_1/v1", "too_few_points")],
            seconds=1.5,
        ),
    ]


def test_merge_counts_splits_categories_skips_failures_and_time(summaries):
    m = merge_manifests(summaries, config={"dataset": "smoke"}, seed=7)
    assert (m["kind"], m["format_version"], m["config"], m["seed"]) == (
        "manifest", FORMAT_VERSION, {"dataset": "smoke"}, 7)
    assert m["shards"] == [{"path": "shards/shard_0.h5", "num_samples": 3},
                           {"path": "shards/shard_2.h5", "num_samples": 1}]
    assert [s["shard"] for s in m["samples"]] == [0, 0, 0, 1]
    assert m["counts"] == {
        "total": 4,
        "by_split": {"train": 2, "val": 1, "test": 1},
        "by_category": {"door": 2, "oven": 2},
        "by_split_category": {"train": {"door": 2}, "val": {"oven": 1}, "test": {"oven": 1}},
    }
    assert m["objects"] == {
        "door_0": {"category": "door", "split": "train", "num_samples": 2},
        "oven_0": {"category": "oven", "split": "val", "num_samples": 1},
        "oven_1": {"category": "oven", "split": "test", "num_samples": 1},
    }
    assert m["skipped"] == {"total": 3, "by_reason": {"part_out_of_view": 1, "too_few_points": 2}}
    assert m["failures"] == [{"object_id": "bad_0", "error": "bad mesh"}]
    assert m["seconds"] == {"total": 8.0, "per_view": 2.0}


def test_write_read_round_trip_is_atomic_json(summaries, tmp_path):
    m = merge_manifests(summaries)
    path = write_manifest(tmp_path / "manifest.json", m)
    assert read_manifest(path) == m == json.loads(path.read_text())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["manifest.json"]
    write_manifest(tmp_path / "s.json", summaries[0])
    assert merge_manifests([read_manifest(tmp_path / "s.json")])["counts"]["total"] == 3


def test_empty_merge_has_zero_counts_and_no_rate():
    m = merge_manifests([])
    assert m["counts"]["by_split"] == {"train": 0, "val": 0, "test": 0}
    assert m["seconds"] == {"total": 0.0, "per_view": None}


def test_duplicates_and_conflicts_are_refused(summaries):
    with pytest.raises(ValueError, match="appears in two summaries"):
        merge_manifests([summaries[0], summaries[0]])
    again = shard_summary(shard="shards/shard_9.h5", samples=[entry("door_0/v1", "door", "train")],
                          seconds=1.0)
    with pytest.raises(ValueError, match="'door_0/v1' is repeated"):
        merge_manifests([summaries[0], again])
    moved = shard_summary(shard="shards/shard_9.h5", samples=[entry("door_0/v9", "door", "val")],
                          seconds=1.0)
    with pytest.raises(ValueError, match="object 'door_0' is door/train and door/val"):
        merge_manifests([summaries[0], moved])


def test_bad_summaries_and_versions_are_refused(summaries, tmp_path):
    with pytest.raises(ValueError, match="unknown split"):
        shard_summary(shard="s.h5", samples=[entry("a/v0", "door", "dev")], seconds=1)
    with pytest.raises(ValueError, match="has samples but no shard"):
        shard_summary(shard=None, samples=[entry("a/v0", "door", "train")], seconds=1)
    with pytest.raises(ValueError, match="'seconds' must be a non-negative"):
        shard_summary(shard=None, samples=[], seconds=-1)
    with pytest.raises(ValueError, match="needs non-empty str"):
        shard_summary(shard=None, samples=[], failures=[{"object_id": "x", "error": ""}], seconds=0)
    (tmp_path / "old.json").write_text(json.dumps({**summaries[0], "format_version": 0}))
    with pytest.raises(ValueError, match="format_version 0"):
        read_manifest(tmp_path / "old.json")
    with pytest.raises(ValueError, match="expected 'shard_summary'"):
        merge_manifests([merge_manifests(summaries)])
