"""A trained flow net as a function of a view: what the direction methods of the benchmark, the
rollouts and `vitacman-infer` feed their estimators."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np


def network_flow(checkpoint: str, model: str | None, num_points: int, seed: int = 0):
    """The flow a trained checkpoint predicts for part k of a view, on every point.

    The view's points are dealt at random (seeded) into chunks of `num_points` (the training
    density; the last chunk is topped up by repetition), predicted as one batch, and put back:
    every point gets the flow the network predicts for it in a cloud like the ones it saw.
    """
    import torch

    from vitacman.models.lightning import load_flow_model

    path = Path(checkpoint)
    if not path.exists():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    net = load_flow_model(path, expect_name=model)

    def predict(view: Mapping, k: int) -> np.ndarray:
        n = len(view["points"])
        order = np.random.default_rng(seed).permutation(n)
        chunks = -(-n // num_points)
        order = np.resize(order, chunks * num_points).reshape(chunks, num_points)
        with torch.no_grad():
            flow = net(torch.from_numpy(view["points"][order].astype(np.float32)),
                       torch.from_numpy(view["normals"][order].astype(np.float32)),
                       torch.from_numpy(view["movable"][order] == k))
        out = np.zeros((n, 3), np.float32)
        out[order.ravel()] = flow.reshape(-1, 3).numpy()
        return out

    return predict
