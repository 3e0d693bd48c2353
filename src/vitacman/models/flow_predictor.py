"""A trained flow net as a function of a view: what the direction methods of the benchmark, the
rollouts and `vitacman-infer` feed their estimators."""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from vitacman.geometry.crop import part_window

PAPER_DENSITY = 8192  # points per cloud of the paper's nets (and of the released one)


def check_density(path: Path, num_points: int | None) -> int:
    """The points per network pass for the net of `path`: `num_points`, or where None the
    density it was trained at (PAPER_DENSITY where the file records none). A density other
    than the recorded one is used as given, with one warning line."""
    from vitacman.models.checkpoints import trained_density

    trained = trained_density(path)
    if num_points is None:
        return trained or PAPER_DENSITY
    if trained is not None and int(num_points) != trained:
        warnings.warn(f"{path}: trained at {trained} points a cloud, fed {num_points} a pass "
                      f"(num_points={num_points}); its flow is best at its own density "
                      f"(num_points={trained}, or null to take it from the checkpoint)",
                      stacklevel=3)
    return int(num_points)


# (checkpoint, its mtime, model, num_points, seed, passes) -> {(sample_id, part, points): flow}: the
# predictions of `memoize=True` predictors, shared by every predictor of the same net in this
# process (the trials of a study score the same views with the same net); `_LAST` keeps only
# the latest prediction of each net, for methods that share one net on the same part
_MEMO: dict[tuple, dict[tuple[str, int, int], np.ndarray]] = {}
_LAST: dict[tuple, dict[tuple[str, int, int], np.ndarray]] = {}
# clouds per forward pass: larger batches are memory-bound on a CPU (256 clouds of 1024 points
# took 1.5x as long in one batch as in batches of 64 on one thread; a 1920x1080 capture's part
# at 8 passes is 470 clouds; benchmarks/bench_flownet.py)
BATCH_CLOUDS = 64
# geometry_key -> (points array, deal indices, FlowNet.geometry of each batch): the latest
# clouds' point operations, shared by every net of that key (the parts of a view, the methods
# of a benchmark) fed the same points in the same deals
_GEOMETRY: dict[tuple, tuple[np.ndarray, np.ndarray, object]] = {}


def shared_geometry(net, points: np.ndarray, order: np.ndarray, clouds) -> list:
    """`net.geometry` of each batch of BATCH_CLOUDS of the clouds points[order] (B,
    num_points, 3), reused from the last call of a net with the same geometry key on the same
    points and deals."""
    cached = _GEOMETRY.get(net.geometry_key)
    if cached is not None and cached[0] is points and np.array_equal(cached[1], order):
        return cached[2]
    geometry = [net.geometry(clouds[i:i + BATCH_CLOUDS])
                for i in range(0, len(clouds), BATCH_CLOUDS)]
    _GEOMETRY[net.geometry_key] = (points, order, geometry)
    return geometry


def network_flow(checkpoint: str | Path | Sequence[str | Path], model: str | None,
                 num_points: int | None, seed: int = 0, memoize: bool = False,
                 passes: int = 1):
    """The flow a trained checkpoint predicts for part k of a view, on every point.

    `num_points` None: the density the checkpoint records it was trained at (8192, the
    paper's, where it records none); a number other than the recorded one is used as given,
    with one warning line saying so.

    `checkpoint` a list of checkpoints (nets of one model trained with different seeds): an
    ensemble, each point's flow the mean of the nets' flows, every net fed the same deals.

    The view's points are dealt at random (seeded) into chunks of `num_points` (the training
    density; the last chunk is topped up by repetition), predicted as one batch, and put back:
    every point gets the flow the network predicts for it in a cloud like the ones it saw.
    `passes` > 1 deals the points again that many times (the first deal is the one-pass deal)
    and averages each point's predictions over the deals (test-time averaging over the random
    contexts a point is seen in); the clouds of every deal run in batches of BATCH_CLOUDS.
    A net trained on a window around the part (its `crop_margin`, recorded in the checkpoint)
    sees only the points of that window around part k; the others get zero flow.
    The point operations of a pass (sampling, grouping, interpolation: most of its time) depend
    on the clouds alone, so the parts of a view and the nets fed the same deals share them
    (`shared_geometry`): the same flow as a pass of its own.
    `memoize`: keep each (view `sample_id`, part, number of points) prediction in memory for
    later predictors of the same checkpoint and settings (a study's trials); the prediction is
    deterministic. Without it, predictors of one net still share their latest prediction
    (two methods on the same net and part run it once). Views without a `sample_id` are
    never cached.
    """
    if not isinstance(checkpoint, str | Path):
        nets = [network_flow(c, model, num_points, seed, memoize, passes) for c in checkpoint]
        if not nets:
            raise ValueError("network_flow: an empty list of checkpoints")
        if len(nets) == 1:
            return nets[0]
        return lambda view, k: np.mean([net(view, k) for net in nets], axis=0)

    import torch

    from vitacman.models.nets import load_flow_model

    path = Path(checkpoint)
    if not path.exists():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    if passes < 1:
        raise ValueError(f"passes must be at least 1, got {passes}")
    net = load_flow_model(path, expect_name=model)
    num_points = check_density(path, num_points)
    net_key = (str(path.resolve()), path.stat().st_mtime_ns, model, num_points, seed, passes)
    memo = _MEMO.setdefault(net_key, {}) if memoize else _LAST.setdefault(net_key, {})

    def predict(view: Mapping, k: int) -> np.ndarray:
        if "sample_id" not in view:  # a view of no dataset (a capture, a rollout's render)
            return _predict(view, k)
        key = (str(view["sample_id"]), k, len(view["points"]))
        if key not in memo:
            if not memoize:
                memo.clear()
            memo[key] = _predict(view, k)
        return memo[key]

    def _predict(view: Mapping, k: int) -> np.ndarray:
        n = len(view["points"])
        seen = np.flatnonzero(part_window(view["points"], view["movable"] == k, net.crop_margin))
        chunks = -(-len(seen) // num_points)
        rngs = [np.random.default_rng(seed if p == 0 else (seed, p)) for p in range(passes)]
        # (passes, chunks, num_points) indices into the view's points, one deal a pass
        deals = np.stack([np.resize(seen[rng.permutation(len(seen))], chunks * num_points)
                          for rng in rngs]).reshape(passes, chunks, num_points)
        order = deals.reshape(-1, num_points)
        with torch.no_grad():
            clouds = torch.from_numpy(view["points"][order].astype(np.float32))
            normals = torch.from_numpy(view["normals"][order].astype(np.float32))
            mask = torch.from_numpy(view["movable"][order] == k)
            geometry = shared_geometry(net, view["points"], order, clouds)
            flow = torch.cat([net(clouds[b:b + BATCH_CLOUDS], normals[b:b + BATCH_CLOUDS],
                                  mask[b:b + BATCH_CLOUDS], geometry=g)
                              for b, g in zip(range(0, len(clouds), BATCH_CLOUDS), geometry,
                                              strict=True)])
        flow = flow.reshape(passes, chunks * num_points, 3).numpy()
        out = np.zeros((passes, n, 3), np.float32)
        for p in range(passes):  # a point repeated to top up a deal keeps its last prediction
            out[p, deals[p].ravel()] = flow[p]
        return out.mean(axis=0)

    return predict
