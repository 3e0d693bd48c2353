"""Nearest neighbours of point sets (k-d tree, CPU)."""

from __future__ import annotations

import os

import numpy as np
from scipy.spatial import cKDTree


def knn_indices(points: np.ndarray, k: int, queries: np.ndarray | None = None) -> np.ndarray:
    """Indices (M, k) of the k nearest points (N, 3) to each query (M, 3); a point is its own
    nearest neighbour when queries are the points themselves (the default)."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"knn_indices: points must be (N, 3), got {points.shape}")
    if not 1 <= k <= len(points):
        raise ValueError(f"knn_indices: k={k} needs 1 <= k <= number of points ({len(points)})")
    queries = points if queries is None else np.asarray(queries, dtype=np.float64)
    tree = cKDTree(points, balanced_tree=False, compact_nodes=False)
    _, idx = tree.query(queries, k=k, workers=min(os.cpu_count() or 1, 4))
    return np.asarray(idx, dtype=np.int64).reshape(len(queries), k)
