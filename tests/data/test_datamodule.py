"""The flow DataModule: (view, part) samples, seeded subsampling, augmentations, errors."""

import json

import numpy as np
import pytest
import torch
from tests.models.conftest import write_synthetic_dataset

from vitacman.data.datamodule import FlowDataModule, FlowPartDataset, rotation_y


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("flowdata")
    write_synthetic_dataset(root, n_train=6, n_val=2, n=300)
    return root


def test_one_sample_per_view_and_part(dataset):
    ds = FlowPartDataset(dataset / "manifest.json", "train", num_points=128)
    assert len(ds) == 12 and sorted(set(ds.index[:, 1].tolist())) == [1, 2]
    item = ds[3]
    view = ds.views[int(ds.index[3, 0])]
    k = item["part"]
    assert item["points"].shape == (128, 3) and item["mask"].shape == (128,)
    # the subsample is a subset of the view, the flow is part k's and zero off the part
    rows = {tuple(p) for p in view["points"]}
    assert all(tuple(p) in rows for p in item["points"])
    assert np.all(item["flow"][item["mask"] == 0] == 0)
    assert np.abs(item["flow"][item["mask"] == 1]).sum() > 0
    np.testing.assert_array_equal(item["joint_axis"], view["joint_axis"][k - 1])


def test_min_part_points_filters_parts(dataset):
    assert len(FlowPartDataset(dataset / "manifest.json", "train", 64,
                               min_part_points=10_000)) == 0


def test_subsampling_is_seeded_and_pads_small_views(dataset):
    a = FlowPartDataset(dataset / "manifest.json", "train", 128, seed=3)
    b = FlowPartDataset(dataset / "manifest.json", "train", 128, seed=3)
    np.testing.assert_array_equal(a[0]["points"], b[0]["points"])
    b.set_epoch(1)
    assert not np.array_equal(a[0]["points"], b[0]["points"])
    big = FlowPartDataset(dataset / "manifest.json", "train", 500)  # views hold 300 points
    assert big[0]["points"].shape == (500, 3)


def test_rotation_moves_points_normals_flow_and_joint_together(dataset):
    plain = FlowPartDataset(dataset / "manifest.json", "train", 128, seed=1)
    rot = FlowPartDataset(dataset / "manifest.json", "train", 128, seed=1,
                          augment={"rotate_deg": 40.0})
    a, b = plain[1], rot[1]
    # recover the rotation from the points and check every other field obeys it
    R = np.linalg.lstsq(a["points"], b["points"], rcond=None)[0].T
    angle = np.arctan2(R[0, 2], R[0, 0])
    np.testing.assert_allclose(R, rotation_y(angle), atol=1e-4)
    assert 0 < abs(np.degrees(angle)) <= 40
    for key in ("normals", "flow"):
        np.testing.assert_allclose(b[key], a[key] @ R.T, atol=1e-5)
    np.testing.assert_allclose(b["joint_axis"], R @ a["joint_axis"], atol=1e-5)
    np.testing.assert_allclose(b["joint_origin"], R @ a["joint_origin"], atol=1e-5)


def test_jitter_moves_points_only(dataset):
    plain = FlowPartDataset(dataset / "manifest.json", "train", 128, seed=1)
    jit = FlowPartDataset(dataset / "manifest.json", "train", 128, seed=1,
                          augment={"jitter_sigma": 0.01, "jitter_clip": 0.02})
    a, b = plain[0], jit[0]
    d = np.abs(b["points"] - a["points"])
    assert 0 < d.max() <= 0.02 + 1e-6
    np.testing.assert_array_equal(a["flow"], b["flow"])


def test_datamodule_batches(dataset):
    dm = FlowDataModule(dataset, num_points=64, batch_size=4)
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    assert batch["points"].shape == (4, 64, 3) and batch["points"].dtype == torch.float32
    assert batch["joint_type"].shape == (4,) and len(batch["sample_id"]) == 4
    assert len(dm.val_set) == 4


def test_more_datasets_add_their_train_and_val_views(tmp_path, dataset):
    other = tmp_path / "other"
    write_synthetic_dataset(other, n_train=3, n_val=1, n=300, seed=1, prefix="proc")
    alone = FlowDataModule(dataset, num_points=64)
    both = FlowDataModule(dataset, num_points=64, more_datasets=[other])
    alone.setup("fit")
    both.setup("fit")
    assert len(both.train_set) == len(alone.train_set) + 2 * 3  # two parts a view
    assert len(both.val_set) == len(alone.val_set) + 2 * 1
    ids = [both.train_set[i]["sample_id"] for i in range(len(both.train_set))]
    assert ids[: len(alone.train_set)] == [alone.train_set[i]["sample_id"]
                                           for i in range(len(alone.train_set))]
    assert all(i.startswith("proc_") for i in ids[len(alone.train_set):])
    with pytest.raises(ValueError, match="more than one"):  # the same views twice
        FlowDataModule(dataset, num_points=64, more_datasets=[dataset]).setup("fit")


def test_clear_errors(tmp_path, dataset):
    with pytest.raises(FileNotFoundError, match="no dataset"):
        FlowDataModule(tmp_path / "missing")
    manifest = json.loads((dataset / "manifest.json").read_text())
    bad = tmp_path / "old"
    bad.mkdir()
    (bad / "manifest.json").write_text(json.dumps({**manifest, "format_version": 0}))
    with pytest.raises(ValueError, match="format_version"):
        FlowDataModule(bad)
    empty = tmp_path / "empty"
    empty.mkdir()
    counts = {**manifest["counts"], "by_split": {"train": 0, "val": 0, "test": 0}}
    (empty / "manifest.json").write_text(json.dumps({**manifest, "samples": [], "shards": [],
                                                     "counts": counts}))
    with pytest.raises(ValueError, match="no 'train' samples"):
        FlowDataModule(empty)


def test_scale_grows_points_flow_and_origin_together(dataset):
    plain = FlowPartDataset(dataset / "manifest.json", "train", 128, seed=1)
    big = FlowPartDataset(dataset / "manifest.json", "train", 128, seed=1,
                          augment={"scale": [1.5, 2.0]})
    a, b = plain[2], big[2]
    s = float(np.median(b["points"] / a["points"]))
    assert 1.5 <= s <= 2.0
    for key in ("points", "flow", "joint_origin"):
        np.testing.assert_allclose(b[key], a[key] * s, rtol=1e-5, atol=1e-7)
    for key in ("normals", "joint_axis", "mask"):
        np.testing.assert_array_equal(b[key], a[key])


def test_point_dropout_replaces_points_by_the_first_in_every_field(dataset):
    plain = FlowPartDataset(dataset / "manifest.json", "train", 256, seed=1)
    drop = FlowPartDataset(dataset / "manifest.json", "train", 256, seed=1,
                           augment={"dropout_max": 0.9})
    fractions = []
    for i in range(6):
        a, b = plain[i], drop[i]
        replaced = np.any(b["points"] != a["points"], axis=1)
        fractions.append(replaced.mean())
        for key in ("points", "normals", "flow", "mask"):
            np.testing.assert_array_equal(b[key][~replaced], a[key][~replaced])
            np.testing.assert_array_equal(b[key][replaced],
                                          np.broadcast_to(a[key][0], b[key][replaced].shape))
    assert 0 < max(fractions) <= 0.9 + 0.1 and min(fractions) < max(fractions)


def test_normal_noise_tilts_unit_normals_only(dataset):
    plain = FlowPartDataset(dataset / "manifest.json", "train", 256, seed=1)
    noisy = FlowPartDataset(dataset / "manifest.json", "train", 256, seed=1,
                            augment={"normal_sigma": 0.1})
    a, b = plain[0], noisy[0]
    np.testing.assert_allclose(np.linalg.norm(b["normals"], axis=1), 1.0, atol=1e-5)
    tilt = np.arccos(np.clip((a["normals"] * b["normals"]).sum(1), -1, 1))
    # 3-D noise of std 0.1 on a unit vector: its 2 tangent components tilt it by a Rayleigh
    # angle of scale ~0.1 rad (mean 0.125); 256 normals put the mean well inside [0.08, 0.17]
    assert 0.08 < tilt.mean() < 0.17
    for key in ("points", "flow", "mask"):
        np.testing.assert_array_equal(b[key], a[key])


def test_a_crop_margin_samples_the_window_around_the_part_only(dataset):
    from vitacman.geometry import part_window

    whole = FlowPartDataset(dataset / "manifest.json", "train", 128)
    crop = FlowPartDataset(dataset / "manifest.json", "train", 128, crop_margin=0.1)
    fractions = []
    for i in range(len(crop)):
        item, view = crop[i], crop.views[int(crop.index[i, 0])]
        window = part_window(view["points"], view["movable"] == item["part"], 0.1)
        rows = {tuple(p) for p in view["points"][window]}
        assert all(tuple(p) in rows for p in item["points"])
        fractions.append((item["mask"].mean(), whole[i]["mask"].mean()))
    cropped, scene = np.mean(fractions, axis=0)
    assert cropped > scene  # the window holds more of the part than the scene does
