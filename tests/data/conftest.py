"""Synthetic view samples of the contract's shapes: rectangles and discs as part masks."""

from __future__ import annotations

import numpy as np
import pytest


def make_view(rng: np.random.Generator, sample_id: str = "obj_0000/v000", *,
              object_id: str | None = None, category: str = "storage_furniture",
              split: str = "train", H: int = 48, W: int = 64, N: int = 300, K: int = 2) -> dict:
    """A random view: part k is a rectangle (k odd) or a disc (k even) with a small handle
    rectangle that sticks out of the part's region by a few pixels."""
    movable_image = np.zeros((H, W), np.int16)
    holdable_image = np.zeros((H, W), np.int16)
    vv, uu = np.mgrid[:H, :W]
    for k in range(1, K + 1):
        v0, u0 = int(rng.integers(2, H - 14)), int(rng.integers(2, W - 14))
        if k % 2:
            movable_image[v0:v0 + 12, u0:u0 + 12] = k
        else:
            movable_image[(vv - v0 - 6) ** 2 + (uu - u0 - 6) ** 2 <= 30] = k
        holdable_image[v0 + 4:v0 + 8, u0 + 9:u0 + 14] = k
    pixels = np.stack([rng.integers(0, H, N), rng.integers(0, W, N)], axis=1).astype(np.int32)
    movable = movable_image[pixels[:, 0], pixels[:, 1]]
    flows = rng.normal(size=(K, N, 3)).astype(np.float32)
    flows *= (movable[None, :, None] == np.arange(1, K + 1)[:, None, None])
    K_cam = np.array([[50.0, 0, W / 2], [0, 50.0, H / 2], [0, 0, 1]], np.float32)
    return {
        "sample_id": sample_id,
        "object_id": object_id or sample_id.split("/")[0],
        "category": category,
        "split": split,
        "rgb": rng.integers(0, 256, (H, W, 3), dtype=np.uint8),
        "depth": rng.uniform(0.5, 2.0, (H, W)).astype(np.float32),
        "movable_image": movable_image,
        "holdable_image": holdable_image,
        "pixels": pixels,
        "points": rng.normal(size=(N, 3)).astype(np.float32),
        "colors": rng.integers(0, 256, (N, 3), dtype=np.uint8),
        "normals": rng.normal(size=(N, 3)).astype(np.float32),
        "movable": movable,
        "holdable": holdable_image[pixels[:, 0], pixels[:, 1]],
        "flows": flows,
        "joint_type": rng.integers(0, 2, K).astype(np.int8),
        "joint_axis": rng.normal(size=(K, 3)).astype(np.float32),
        "joint_origin": rng.normal(size=(K, 3)).astype(np.float32),
        "open_sign": rng.choice([-1, 1], K).astype(np.int8),
        "joint_limits": np.sort(rng.uniform(-1, 2, (K, 2)), axis=1).astype(np.float32),
        "flow_delta": np.full(K, 0.01, np.float32),
        "qpos": rng.uniform(0, 1, K).astype(np.float32),
        "visible_points": np.bincount(movable, minlength=K + 1)[1:].astype(np.int32),
        "part_semantic": np.array([b"hinge_door", b"slider_drawer"] * K, "S32")[:K],
        "intrinsics": K_cam,
        "T_world_cam": np.eye(4, dtype=np.float32),
    }


@pytest.fixture
def view(rng):
    """Factory: view(sample_id, **kwargs) -> a synthetic view sample from the seeded rng."""
    return lambda sample_id="obj_0000/v000", **kwargs: make_view(rng, sample_id, **kwargs)

