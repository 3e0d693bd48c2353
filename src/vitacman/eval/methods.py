"""Methods of the direction benchmark from their configs (`conf/method/`): an estimator and
the flow it is fed (ground truth, none, or a trained network's prediction from a checkpoint
written by `vitacman-train`)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from hydra.utils import instantiate

from vitacman.eval.direction import Method, MethodUnavailable, ground_truth_flow, no_flow

# The paper's column order, then the estimator's own upper bound.
ORDER = ("flowbot3d", "normal_only", "no_normal", "vitacman", "oracle")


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


def build_method(name: str, cfg: Mapping) -> Method:
    """One method; MethodUnavailable when it needs a checkpoint it was not given."""
    source = cfg.get("flow_source")
    if source == "ground_truth":
        flow = ground_truth_flow
    elif source is None:
        flow = no_flow
    elif source == "network":
        if not cfg.get("checkpoint"):
            raise MethodUnavailable(
                f"no checkpoint: train its network with vitacman-train and pass "
                f"eval.methods.{name}.checkpoint=/path/to/last.ckpt")
        flow = network_flow(cfg["checkpoint"], cfg.get("model"), int(cfg.get("num_points", 8192)),
                            int(cfg.get("seed", 0)))
    else:
        raise ValueError(f"method {name}: flow_source must be network, ground_truth or null, "
                         f"got {source!r}")
    return Method(name, instantiate(cfg["estimator"]), flow)


def build_methods(methods: Mapping[str, Mapping]) -> tuple[list[Method], dict[str, str]]:
    """The runnable methods in the paper's order, and {name: reason} for the others."""
    names = [n for n in ORDER if n in methods] + [n for n in methods if n not in ORDER]
    built, skipped = [], {}
    for name in names:
        try:
            built.append(build_method(name, methods[name]))
        except MethodUnavailable as err:
            skipped[name] = str(err)
    return built, skipped
