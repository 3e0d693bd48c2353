"""Synthetic flow datasets (no renderer): a fixed back wall and two movable fronts, a door on a
vertical hinge and a door or a drawer beside it, with their exact small-opening flows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vitacman.data.manifest import merge_manifests, shard_summary, write_manifest
from vitacman.data.shards import ShardWriter

TINY_NET = {
    "in_features": ["mask", "normals"],
    "sa": [
        {"npoint_ratio": 4, "radii": [0.05, 0.1], "nsamples": [8, 16], "mlps": [[8, 8], [8, 8]]},
        {"npoint_ratio": 4, "radii": [0.1, 0.2], "nsamples": [8, 16], "mlps": [[16], [16]]},
        {"npoint_ratio": 4, "radii": [0.2, 0.4], "nsamples": [8, 16], "mlps": [[32], [32]]},
        {"npoint_ratio": 4, "radii": [0.4, 0.8], "nsamples": [8, 16], "mlps": [[32], [32]]},
    ],
    "fp": [[32, 32], [32], [32], [32]],
    "head": [32],
    "dropout": 0.0,
}


def save_flownet(path: Path, net_cfg: dict = TINY_NET, seed: int = 0,
                 data: dict | None = None):
    """A flownet of `net_cfg`, initialised from `seed` (the global RNG left as it was) with its
    output layer drawn from N(0, 1) so that it predicts a nonzero flow everywhere, saved where
    `network_flow` loads it (with `data`, what it records it was trained on); returns the
    net."""
    import torch

    from vitacman.models.nets import build_net

    config = {"name": "flownet", "kind": "vitacman", "net": net_cfg}
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        net = build_net(config)
        torch.nn.init.normal_(net.mlp_out[-1].weight)
    torch.save({"model": net.state_dict(), "name": "flownet", "config": config,
                **({"data": data} if data else {})}, path)
    return net


def rect(rng, n, x, y, z):
    return np.stack([rng.uniform(*x, n), rng.uniform(*y, n), np.full(n, z)], 1)


def synthetic_view(rng: np.random.Generator, sample_id: str, split: str, n: int = 600) -> dict:
    """A cabinet front seen head-on (camera frame), K = 2 parts; see the module docstring."""
    z_front, z_wall = rng.uniform(0.9, 1.3), 0.0
    z_wall = z_front + 0.3
    top, bottom = rng.uniform(-0.35, -0.25), rng.uniform(0.25, 0.35)
    mid = rng.uniform(-0.05, 0.05)
    n_wall, n_left = n // 3, n // 3
    wall = rect(rng, n_wall, (-0.6, 0.6), (-0.5, 0.5), z_wall)
    left = rect(rng, n_left, (-0.4, mid), (top, bottom), z_front)
    right = rect(rng, n - n_wall - n_left, (mid, 0.4), (top, bottom), z_front)
    points = np.concatenate([wall, left, right]).astype(np.float32)
    movable = np.repeat(np.array([0, 1, 2], np.int16), [len(wall), len(left), len(right)])
    drawer = bool(rng.integers(2))
    axis = np.array([[0, 1, 0], [0, 0, -1] if drawer else [0, 1, 0]], np.float32)
    origin = np.array([[-0.4, 0, z_front], [0.4, 0, z_front]], np.float32)
    sign = np.array([1, 1 if drawer else -1], np.int8)
    delta = np.array([0.05, 0.02 if drawer else 0.05], np.float32)
    flows = np.zeros((2, n, 3), np.float32)
    for k in range(2):
        on = movable == k + 1
        if k == 1 and drawer:
            flows[k, on] = sign[k] * delta[k] * axis[k]
        else:
            flows[k, on] = sign[k] * delta[k] * np.cross(axis[k], points[on] - origin[k])
    normals = np.tile(np.array([0, 0, -1], np.float32), (n, 1))
    H = W = 4
    return {
        "sample_id": sample_id, "object_id": sample_id.split("/")[0],
        "category": "storage_furniture", "split": split,
        "rgb": np.zeros((H, W, 3), np.uint8), "depth": np.ones((H, W), np.float32),
        "movable_image": np.zeros((H, W), np.int16), "holdable_image": np.zeros((H, W), np.int16),
        "pixels": np.zeros((n, 2), np.int32), "points": points,
        "colors": np.zeros((n, 3), np.uint8), "normals": normals, "movable": movable,
        "holdable": np.zeros(n, np.int16), "flows": flows,
        "joint_type": np.array([0, 1 if drawer else 0], np.int8),
        "joint_axis": axis, "joint_origin": origin, "open_sign": sign,
        "joint_limits": np.array([[0, 1.5], [0, 1.5]], np.float32), "flow_delta": delta,
        "qpos": np.zeros(2, np.float32),
        "visible_points": np.array([len(left), len(right)], np.int32),
        "part_semantic": np.array([b"hinge_door", b"slider_drawer" if drawer else b"hinge_door"],
                                  "S32"),
        "intrinsics": np.eye(3, dtype=np.float32), "T_world_cam": np.eye(4, dtype=np.float32),
    }


def write_synthetic_dataset(root: Path, n_train: int = 16, n_val: int = 4, n: int = 600,
                            seed: int = 0, prefix: str = "obj") -> Path:
    """A one-shard dataset with a manifest under `root` (objects `<prefix>_<i>`); returns the
    manifest path."""
    rng = np.random.default_rng(seed)
    views = [synthetic_view(rng, f"{prefix}_{i:03d}/v000", "train" if i < n_train else "val", n)
             for i in range(n_train + n_val)]
    with ShardWriter(root / "shards" / "shard_0000.h5", compression=None) as writer:
        for v in views:
            writer.write(v)
    summary = shard_summary(shard="shards/shard_0000.h5", samples=views, seconds=0.0)
    return write_manifest(root / "manifest.json", merge_manifests([summary]))


@pytest.fixture(scope="session")
def synthetic_dataset(tmp_path_factory) -> Path:
    """The dataset root of a 16 train + 4 val view synthetic dataset (2 parts per view)."""
    root = tmp_path_factory.mktemp("synthetic_flow")
    write_synthetic_dataset(root)
    return root


@pytest.fixture(scope="session", autouse=True)
def _one_thread():
    """One intra-op thread: on the 2-core CI machine two threads contend and run 3-10x slower
    for these small clouds."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def train_overrides(dataset: Path, run_dir: Path, epochs: int = 6, model: str = "flownet"):
    """A tiny, fast vitacman-train config on `dataset` (512-point clouds, TINY_NET widths)."""
    return ["experiment=flownet_smoke", f"model={model}", f"datamodule.dataset={dataset}",
            f"paths.run_dir={run_dir}", "logger=csv", "datamodule.num_points=512",
            "datamodule.batch_size=4", "datamodule.augment.rotate_deg=10",
            f"trainer.max_epochs={epochs}", "+trainer.enable_progress_bar=false",
            "+trainer.enable_model_summary=false", "model.metrics.angle_samples=4",
            "trainer.deterministic=true"]
