"""Local rigid-transform samples from a displacement flow (the official scheme).

For every point of the movable part (or a random subset), the Kabsch fit of (p, p + q) over
its k nearest neighbours gives one transform sample T_i = (R_i, t_i).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from vitacman.geometry import kabsch_flow_neighbourhoods, knn_indices


class TransformSamples(NamedTuple):
    """R (M, 3, 3), t (M, 3), valid (M,), centres (M,) indices of the neighbourhood centres."""

    R: np.ndarray
    t: np.ndarray
    valid: np.ndarray
    centres: np.ndarray


def local_transform_samples(
    points: np.ndarray,
    flow: np.ndarray,
    k: int = 16,
    max_samples: int | None = None,
    rng: np.random.Generator | None = None,
    neighbours: np.ndarray | None = None,
) -> TransformSamples:
    """One local Kabsch fit per point of the part: points (N, 3), flow (N, 3) in one frame.

    k is capped at N; max_samples (None = all points) draws that many centres without
    replacement from `rng` (default seed 0). neighbours: `knn_indices(points, K)` for some
    K >= k (each point's K nearest, nearest first), when already searched: its first k columns
    are the neighbourhoods (estimators of one part at several k share one search).
    """
    n = len(points)
    if n < 3:
        raise ValueError(f"local_transform_samples: need at least 3 points, got {n}")
    k = min(k, n)
    if k < 3:
        raise ValueError(f"local_transform_samples: k must be >= 3, got {k}")
    centres = np.arange(n)
    if max_samples is not None and max_samples < n:
        centres = np.sort((rng or np.random.default_rng(0)).choice(n, max_samples, replace=False))
    if neighbours is None:
        idx = knn_indices(points, k, queries=points[centres])
    elif neighbours.ndim != 2 or len(neighbours) != n or neighbours.shape[1] < k:
        raise ValueError(f"local_transform_samples: neighbours must be ({n}, >= {k}), got "
                         f"{neighbours.shape}")
    else:
        idx = neighbours[centres, :k]
    fit = kabsch_flow_neighbourhoods(points, flow, idx)
    return TransformSamples(fit.R, fit.t, fit.valid, centres)
