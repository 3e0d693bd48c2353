"""The flow-training data: one sample = one rendered view and one of its movable parts.

`FlowPartDataset` turns the views of one split of a built dataset (its `manifest.json`) into
(view, part) samples whose part has at least `min_part_points` of the view's stored points.
Each sample is a fixed-size cloud, camera frame:

    points, normals (P, 3) float32   mask (P,) float32 (1 on the part)   flow (P, 3) float32
    joint_type int64 (0 revolute, 1 prismatic)   joint_axis, joint_origin (3,)   open_sign
    sample_id str   part int (k, 1-based)

P = `num_points`: a random subset of the view's points (with replacement when it has fewer), or
with `crop_margin` of the points in the window around the part
(`vitacman.geometry.part_window`: its box grown by that many box diagonals), drawn from
`numpy.random.default_rng([seed, index, epoch])` (epoch fixed at 0 outside training), so a run
is reproducible whatever the number of workers. Training augmentations (`augment`, each off at
its default, applied in this order): `rotate_deg`, a random rotation about the camera's
vertical (y) axis of points, normals, flow and the joint axis/origin together; `jitter_sigma`,
Gaussian jitter of the points (clipped at `jitter_clip`); `scale`, a uniform factor from [lo,
hi] on points, flow and joint origin (about the camera centre: the object grows with its
opening, normals and axis unchanged); `dropout_max`, PointNet++'s input dropout, each point
replaced by the cloud's first one with a probability drawn from [0, dropout_max] (every field
together, so the cloud keeps its size); `normal_sigma`, Gaussian noise of that standard
deviation added to each unit normal, then renormalised (about `normal_sigma` rad of tilt; a
zero normal stays zero).
`cache_views`: keep each decoded view in memory after its first read (per process; for small
datasets read by the main process, where decompressing the shards every epoch costs more than
a training step).

`FlowDataModule` serves the manifest's train and val splits (the split config divides the
training categories' objects 8:2; the test categories stay held out) and stacks the clouds;
with `more_datasets`, those of the union of `dataset` and those roots (e.g. real and procedural
objects together).
It also sets the process's CPU layout for training: `num_workers` loader processes and, when
`torch_threads` is given, torch's intra-op threads (`torch.set_num_threads`, in `setup`): on 2
cores loaded by other processes one thread trains the 1024-point smoke net 4-16x faster than
two, whose per-op synchronisation then dominates such small tensors (on 2 quiet cores two
threads are 1.3x faster).
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path

import lightning.pytorch as pl
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, default_collate

from vitacman.data.manifest import read_manifest
from vitacman.data.shards import ViewDataset
from vitacman.geometry.crop import part_window

FIELDS = ("points", "normals", "movable", "flows", "joint_type", "joint_axis", "joint_origin",
          "open_sign")
DEFAULT_AUGMENT = {"rotate_deg": 0.0, "jitter_sigma": 0.0, "jitter_clip": 0.0,
                   "scale": (1.0, 1.0), "dropout_max": 0.0, "normal_sigma": 0.0}


def find_manifest(dataset: str | os.PathLike) -> Path:
    """The manifest of a dataset root (or a manifest path); clear errors when none is there."""
    path = Path(dataset)
    manifest = path if path.suffix == ".json" else path / "manifest.json"
    if not manifest.is_file():
        raise FileNotFoundError(f"no dataset at {path}: {manifest} does not exist (build one "
                                "with vitacman-build, or set dataset.root=...)")
    return manifest


def rotation_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]], np.float32)


class FlowPartDataset(Dataset):
    """(view, part) samples of one split of a manifest (or of the union of a list of them)."""

    def __init__(self, manifest: str | os.PathLike | Sequence[str | os.PathLike], split: str,
                 num_points: int,
                 min_part_points: int = 50, seed: int = 0, augment: Mapping | None = None,
                 cache_views: bool = False, crop_margin: float | None = None):
        self.views = ViewDataset(manifest, fields=FIELDS, split=split)
        self.crop_margin = crop_margin
        self.cache: dict[int, dict] | None = {} if cache_views else None
        self.split, self.num_points, self.seed = split, int(num_points), int(seed)
        self.augment = {**DEFAULT_AUGMENT, **(augment or {})}
        self.epoch = 0
        labels = ViewDataset(manifest, fields=("movable",), split=split)
        index = []
        for v in range(len(labels)):
            counts = np.bincount(labels[v]["movable"].clip(min=0))
            index += [(v, k) for k in range(1, len(counts)) if counts[k] >= min_part_points]
        self.index = np.asarray(index, dtype=np.int64).reshape(-1, 2)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.index)

    def view(self, v: int) -> dict:
        """The stored fields of view v (from the cache when `cache_views`)."""
        if self.cache is None:
            return self.views[v]
        if v not in self.cache:
            self.cache[v] = self.views[v]
        return self.cache[v]

    def __getitem__(self, i: int) -> dict:
        v, k = (int(x) for x in self.index[i])
        view = self.view(v)
        rng = np.random.default_rng([self.seed, i, self.epoch])
        seen = np.flatnonzero(part_window(view["points"], view["movable"] == k, self.crop_margin))
        n = len(seen)
        take = seen[rng.permutation(n)[: self.num_points] if n >= self.num_points
                    else rng.integers(0, n, self.num_points)]
        points, normals = view["points"][take], view["normals"][take]
        flow, mask = view["flows"][k - 1][take], (view["movable"][take] == k)
        axis, origin = view["joint_axis"][k - 1], view["joint_origin"][k - 1]
        if self.augment["rotate_deg"]:
            R = rotation_y(np.deg2rad(rng.uniform(-1, 1) * self.augment["rotate_deg"]))
            points, normals, flow = points @ R.T, normals @ R.T, flow @ R.T
            axis, origin = R @ axis, R @ origin
        if self.augment["jitter_sigma"]:
            noise = rng.normal(0.0, self.augment["jitter_sigma"], points.shape)
            clip = self.augment["jitter_clip"] or np.inf
            points = points + np.clip(noise, -clip, clip)
        lo, hi = self.augment["scale"]
        if (lo, hi) != (1.0, 1.0):
            s = rng.uniform(lo, hi)
            points, flow, origin = points * s, flow * s, origin * s
        if self.augment["dropout_max"]:
            drop = rng.random(len(points)) < rng.uniform(0.0, self.augment["dropout_max"])
            rows = np.where(drop, 0, np.arange(len(points)))
            points, normals, flow, mask = points[rows], normals[rows], flow[rows], mask[rows]
        if self.augment["normal_sigma"]:
            noisy = normals + rng.normal(0.0, self.augment["normal_sigma"], normals.shape)
            length = np.linalg.norm(noisy, axis=-1, keepdims=True)
            valid = np.linalg.norm(normals, axis=-1, keepdims=True) > 0
            normals = np.where(valid, noisy / np.maximum(length, 1e-12), 0.0)
        f32 = np.float32
        return {
            "points": points.astype(f32), "normals": normals.astype(f32),
            "mask": mask.astype(f32), "flow": flow.astype(f32),
            "joint_type": np.int64(view["joint_type"][k - 1]),
            "joint_axis": axis.astype(f32), "joint_origin": origin.astype(f32),
            "open_sign": f32(view["open_sign"][k - 1]),
            "sample_id": self.views.entries[v]["sample_id"], "part": k,
        }


def collate_clouds(items: list[dict]) -> dict:
    """Stack fixed-size clouds into (B, P, ...) tensors; strings become lists."""
    return default_collate(items)


class FlowDataModule(pl.LightningDataModule):
    """Train/val (view, part) samples of a built dataset; see the module docstring."""

    def __init__(self, dataset: str | os.PathLike, num_points: int = 8192, batch_size: int = 32,
                 num_workers: int = 0, min_part_points: int = 50, seed: int = 0,
                 augment: Mapping | None = None, train_split: str = "train",
                 val_split: str = "val", cache_views: bool = False,
                 torch_threads: int | None = None, crop_margin: float | None = None,
                 more_datasets: Sequence[str | os.PathLike] = ()):
        super().__init__()
        roots = [dataset, *(more_datasets or ())]
        self.manifest_paths = [find_manifest(root) for root in roots]
        counts: Counter = Counter()
        for path in self.manifest_paths:
            manifest = read_manifest(path)  # ValueError on a wrong format version
            if manifest.get("kind") != "manifest":
                raise ValueError(f"{path}: a shard summary, not a dataset manifest")
            counts.update(manifest["counts"]["by_split"])
        self.name = " + ".join(str(p.parent) for p in self.manifest_paths)
        for split in (train_split, val_split):
            if not counts.get(split):
                raise ValueError(f"dataset {self.name} has no {split!r} samples "
                                 f"(counts by split: {dict(counts)})")
        self.num_points, self.batch_size, self.num_workers = num_points, batch_size, num_workers
        self.min_part_points, self.seed, self.cache_views = min_part_points, seed, cache_views
        self.torch_threads = torch_threads
        self.crop_margin = None if crop_margin is None else float(crop_margin)
        self.augment = dict(augment or {})
        self.splits = (train_split, val_split)
        self.train_set: FlowPartDataset | None = None
        self.val_set: FlowPartDataset | None = None

    def setup(self, stage: str | None = None) -> None:
        if self.torch_threads:
            torch.set_num_threads(int(self.torch_threads))
        if self.train_set is not None:
            return
        train, val = self.splits
        source = self.manifest_paths[0] if len(self.manifest_paths) == 1 else self.manifest_paths
        self.train_set = FlowPartDataset(source, train, self.num_points,
                                         self.min_part_points, self.seed, self.augment,
                                         self.cache_views, self.crop_margin)
        self.val_set = FlowPartDataset(source, val, self.num_points,
                                       self.min_part_points, self.seed + 1,
                                       cache_views=self.cache_views,
                                       crop_margin=self.crop_margin)
        for name, ds in ((train, self.train_set), (val, self.val_set)):
            if len(ds) == 0:
                raise ValueError(f"{self.name}: no {name!r} view has a movable "
                                 f"part with >= {self.min_part_points} points")

    def _loader(self, ds: Dataset, shuffle: bool) -> DataLoader:
        # training drops a ragged last batch (batch norm needs > 1 cloud) when it can
        return DataLoader(ds, batch_size=self.batch_size, shuffle=shuffle,
                          num_workers=self.num_workers, collate_fn=collate_clouds,
                          drop_last=shuffle and len(ds) > self.batch_size,
                          persistent_workers=False,
                          generator=torch.Generator().manual_seed(self.seed) if shuffle else None)

    def train_dataloader(self) -> DataLoader:
        self.setup()
        return self._loader(self.train_set, shuffle=True)

    def val_dataloader(self) -> DataLoader:
        self.setup()
        return self._loader(self.val_set, shuffle=False)
