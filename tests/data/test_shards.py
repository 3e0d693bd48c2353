"""HDF5 shards: exact round trip, atomic writes, and the dataset over many shards."""

import pickle

import h5py
import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader, DistributedSampler

from vitacman.data import (
    ARRAY_FIELDS,
    STRING_FIELDS,
    ShardReader,
    ShardWriter,
    ViewDataset,
    merge_manifests,
    read_shard,
    shard_summary,
    write_manifest,
)


def assert_same_view(a: dict, b: dict) -> None:
    """Same keys, and per key the same str or the same dtype, shape and values."""
    assert a.keys() == b.keys()
    for key, value in a.items():
        if isinstance(value, str):
            assert b[key] == value, key
        else:
            assert b[key].dtype == value.dtype, key
            np.testing.assert_array_equal(b[key], value, err_msg=key)


def write_shards(view, root, sizes, splits=("train", "val", "test")):
    """Shards root/shards/shard_<s>.h5 of sizes[s] views; the views and the summaries."""
    views, summaries = [], []
    for s, size in enumerate(sizes):
        shard_views = [view(f"obj_{s}{j % 2}/v{j:03d}", N=50 + 10 * j, K=1 + j % 3,
                            split=splits[s % len(splits)]) for j in range(size)]
        with ShardWriter(root / "shards" / f"shard_{s}.h5") as writer:
            for v in shard_views:
                writer.write(v)
        views += shard_views
        summaries.append(shard_summary(shard=f"shards/shard_{s}.h5", samples=shard_views,
                                       seconds=1.0))
    return views, summaries


def test_round_trip_is_exact_in_values_dtypes_and_order(view, tmp_path):
    views = [view(f"obj/v{j}", N=n, K=k) for j, (n, k) in enumerate([(300, 2), (1, 4), (0, 1)])]
    path = tmp_path / "shard.h5"
    with ShardWriter(path) as writer:
        for v in views:
            writer.write(v)
        assert len(writer) == 3
    assert read_shard(path) == ["obj/v0", "obj/v1", "obj/v2"]
    with ShardReader(path) as reader:
        assert len(reader) == 3 and reader.keys() == read_shard(path)
        for j, v in enumerate(views):
            assert_same_view(v, reader[j])
        assert_same_view(views[-1], reader[-1])
        with pytest.raises(IndexError):
            reader[3]


def test_shard_is_plain_compressed_hdf5(view, tmp_path):
    path = tmp_path / "shard.h5"
    with ShardWriter(path, compression="lzf") as writer:
        writer.write(view("obj/v0"))
    with h5py.File(path, "r") as f:
        group = f["samples/000000"]
        assert group.attrs["sample_id"] == "obj/v0"
        assert set(group) == set(ARRAY_FIELDS)
        assert group["rgb"].compression == "lzf" and group["rgb"].chunks == (48, 64, 3)
        assert f["index/sample_id"].asstr()[0] == "obj/v0"


def test_exception_leaves_neither_final_nor_temp_file(view, tmp_path):
    path = tmp_path / "shard.h5"
    with pytest.raises(RuntimeError, match="renderer died"), ShardWriter(path) as writer:
        writer.write(view("obj/v0"))
        assert (tmp_path / "shard.h5.tmp").exists() and not path.exists()
        raise RuntimeError("renderer died")
    assert list(tmp_path.iterdir()) == []


def test_existing_complete_shard_is_untouched_by_a_failed_rewrite(view, tmp_path):
    path = tmp_path / "shard.h5"
    first = view("obj/v0")
    with ShardWriter(path) as writer:
        writer.write(first)
    before = path.read_bytes()
    with pytest.raises(FileExistsError):
        ShardWriter(path).__enter__()
    bad = view("obj/v1")
    bad["qpos"] = bad["qpos"].astype(np.float64)
    with pytest.raises(ValueError, match="'qpos'"), ShardWriter(path, overwrite=True) as writer:
        writer.write(view("obj/v2"))
        writer.write(bad)
    assert path.read_bytes() == before and list(tmp_path.iterdir()) == [path]
    with ShardWriter(path, overwrite=True) as writer:
        writer.write(view("obj/v3"))
    assert read_shard(path) == ["obj/v3"]


def test_rejected_sample_writes_nothing_and_the_shard_goes_on(view, tmp_path):
    bad = view("obj/v1")
    del bad["depth"]
    with ShardWriter(tmp_path / "a.h5") as w:
        w.write(view("obj/v0"))
        for sample in (view("obj/v0"), bad):
            with pytest.raises(ValueError, match="already written|'depth' is missing"):
                w.write(sample)
        w.write(view("obj/v2"))
    assert read_shard(tmp_path / "a.h5") == ["obj/v0", "obj/v2"]


def test_incomplete_file_is_rejected(tmp_path):
    with h5py.File(tmp_path / "b.h5", "w") as f:
        f.create_group("samples")
    with pytest.raises(ValueError, match="not a complete vitacman.views shard"):
        ShardReader(tmp_path / "b.h5")


def test_dataset_over_three_shards_equals_per_shard_reading(view, tmp_path):
    views, _ = write_shards(view, tmp_path, [4, 1, 3])
    paths = [tmp_path / "shards" / f"shard_{s}.h5" for s in range(3)]
    ds = ViewDataset(paths)
    expected = []
    for p in paths:
        with ShardReader(p) as reader:
            expected += [reader[j] for j in range(len(reader))]
    assert len(ds) == len(expected) == 8
    for i, sample in enumerate(expected):
        assert_same_view(sample, ds[i])
        assert_same_view(views[i], ds[i])
    assert ds.entries[4] == {k: views[4][k] for k in STRING_FIELDS}
    with pytest.raises(IndexError):
        ds[8]


def test_fields_filter_reads_only_those_arrays(view, tmp_path):
    views, _ = write_shards(view, tmp_path, [2])
    fields = ("points", "normals", "movable", "flows")
    ds = ViewDataset([tmp_path / "shards" / "shard_0.h5"], fields=fields)
    sample = ds[1]
    assert set(sample) == {"sample_id", "object_id", "category", "split", *fields}
    for name in fields:
        np.testing.assert_array_equal(sample[name], views[1][name])


@pytest.mark.parametrize("open_in_parent", [False, True])
def test_dataloader_with_two_workers_returns_the_same_samples(view, tmp_path, open_in_parent):
    views, _ = write_shards(view, tmp_path, [3, 2, 3])
    ds = ViewDataset(sorted((tmp_path / "shards").glob("*.h5")))
    if open_in_parent:  # workers are forked with open handles in the parent: must not reuse them
        ds[0], ds[7]
    loader = DataLoader(ds, batch_size=None, num_workers=2, shuffle=False)
    got = list(loader)
    assert len(got) == len(views)
    for v, g in zip(views, got, strict=True):
        assert g["sample_id"] == v["sample_id"]
        for name, (dtype, _) in ARRAY_FIELDS.items():
            if dtype.kind == "S":  # byte strings (part_semantic): torch has no tensor of them
                np.testing.assert_array_equal(g[name], v[name], err_msg=name)
                continue
            assert isinstance(g[name], torch.Tensor)
            np.testing.assert_array_equal(g[name].numpy(), v[name], err_msg=name)


def test_dataset_pickles_without_its_open_files(view, tmp_path):
    views, _ = write_shards(view, tmp_path, [2])
    ds = ViewDataset([tmp_path / "shards" / "shard_0.h5"], fields=("qpos",))
    ds[0]
    clone = pickle.loads(pickle.dumps(ds))
    np.testing.assert_array_equal(clone[1]["qpos"], views[1]["qpos"])


def test_distributed_sampler_ranks_partition_the_dataset(view, tmp_path):
    views, _ = write_shards(view, tmp_path, [3, 4])
    ds = ViewDataset(sorted((tmp_path / "shards").glob("*.h5")), fields=("qpos",))
    seen = []
    for rank in range(2):
        sampler = DistributedSampler(ds, num_replicas=2, rank=rank, shuffle=True, seed=3,
                                     drop_last=True)
        seen += [s["sample_id"] for s in DataLoader(ds, batch_size=None, sampler=sampler)]
    assert len(seen) == len(set(seen)) == 6
    assert set(seen) <= {v["sample_id"] for v in views}


def test_dataset_from_manifest_with_split_filter(view, tmp_path):
    views, summaries = write_shards(view, tmp_path, [3, 2, 2])
    write_manifest(tmp_path / "manifest.json", merge_manifests(summaries))
    ds = ViewDataset(tmp_path / "manifest.json")
    assert [ds[i]["sample_id"] for i in range(len(ds))] == [v["sample_id"] for v in views]
    val = ViewDataset(tmp_path / "manifest.json", split="val", fields=("flows",))
    assert [s["sample_id"] for s in val.entries] == [v["sample_id"] for v in views[3:5]]
    np.testing.assert_array_equal(val[1]["flows"], views[4]["flows"])


def test_dataset_category_filter_keeps_only_those_categories_of_the_split(view, tmp_path):
    views = [view(f"{c}_{j}/v000", category=c, split="test")
             for j, c in enumerate(["table", "box", "oven", "box"])]
    with ShardWriter(tmp_path / "shards" / "shard_0.h5") as writer:
        for v in views:
            writer.write(v)
    write_manifest(tmp_path / "manifest.json", merge_manifests(
        [shard_summary(shard="shards/shard_0.h5", samples=views, seconds=1.0)]))
    boxes = ViewDataset(tmp_path / "manifest.json", split="test", categories=["box"])
    assert [e["sample_id"] for e in boxes.entries] == ["box_1/v000", "box_3/v000"]
    assert_same_view(boxes[1], views[3])
    assert len(ViewDataset(tmp_path / "manifest.json", split="val", categories=["box"])) == 0


def test_stale_manifest_is_detected_at_read(view, tmp_path):
    _, summaries = write_shards(view, tmp_path, [2, 2])
    summaries[1]["samples"].reverse()
    write_manifest(tmp_path / "manifest.json", merge_manifests(summaries))
    ds = ViewDataset(tmp_path / "manifest.json")
    ds[1]
    with pytest.raises(ValueError, match="the manifest is stale"):
        ds[2]
    summaries[1]["samples"].pop()
    write_manifest(tmp_path / "manifest.json", merge_manifests(summaries))
    with pytest.raises(ValueError, match="holds 2 samples, the index says 1"):
        ViewDataset(tmp_path / "manifest.json")[2]
