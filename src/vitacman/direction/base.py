"""The direction-estimator interface shared by Vi-TacMan and every baseline."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np


class DirectionEstimate(NamedTuple):
    """direction: (3,) unit vector in the input frame (zeros when invalid); info: a dict with at
    least `valid` (bool) and `reason` (why it is invalid, or "")."""

    direction: np.ndarray
    info: dict[str, Any]

    @property
    def valid(self) -> bool:
        return bool(self.info["valid"])


def invalid(reason: str, **info: Any) -> DirectionEstimate:
    """An invalid estimate: a zero direction and the reason."""
    return DirectionEstimate(np.zeros(3), {"valid": False, "reason": reason, **info})


@dataclass(frozen=True)
class MovableRegion:
    """The movable part's points (M, 3), normals (M, 3) or None, flow (M, 3) or None, and the
    grasp point (3,), all float64 in the same frame (the camera frame in the pipeline)."""

    points: np.ndarray
    normals: np.ndarray | None
    flow: np.ndarray | None
    grasp_point: np.ndarray


def _array(name: str, value: Any, shape_tail: tuple[int, ...], n: int | None) -> np.ndarray:
    arr = np.asarray(value.detach().cpu() if hasattr(value, "detach") else value)
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail or (
        n is not None and arr.shape[0] != n
    ):
        want = ("N" if n is None else str(n),) + tuple(str(s) for s in shape_tail)
        raise ValueError(f"{name} must have shape ({', '.join(want)}), got {arr.shape}")
    return arr


def grasp_vector(grasp_point) -> np.ndarray:
    """The grasp point as a float64 3-vector; ValueError unless it is a finite 3-vector."""
    g = np.asarray(grasp_point, dtype=np.float64).reshape(-1)
    if g.shape != (3,) or not np.isfinite(g).all():
        raise ValueError(f"grasp_point must be a finite 3-vector, got {grasp_point!r}")
    return g


def movable_region(points, normals, movable_mask, flow, grasp_point, *, need_normals: bool,
                   need_flow: bool) -> MovableRegion:
    """Check the estimator inputs and cut out the movable region; raise ValueError on bad input.

    points (N, 3); normals (N, 3) or None; movable_mask (N,) bool or ids (> 0 is movable);
    flow (N, 3) or None; grasp_point (3,).
    """
    pts = _array("points", points, (3,), None)
    n = pts.shape[0]
    mask = _array("movable_mask", movable_mask, (), n).astype(bool)
    if not mask.any():
        raise ValueError("movable_mask is empty: no point belongs to the movable part")
    region_pts = pts[mask].astype(np.float64)
    if not np.isfinite(region_pts).all():
        bad = int((~np.isfinite(region_pts).all(1)).sum())
        raise ValueError(f"points: {bad} movable points are not finite")
    g = grasp_vector(grasp_point)

    region_normals = None
    if need_normals:
        if normals is None:
            raise ValueError("this estimator needs normals, got None")
        region_normals = _array("normals", normals, (3,), n)[mask].astype(np.float64)
    region_flow = None
    if need_flow:
        if flow is None:
            raise ValueError("this estimator needs a flow, got None")
        region_flow = _array("flow", flow, (3,), n)[mask].astype(np.float64)
        if not np.isfinite(region_flow).all():
            bad = int((~np.isfinite(region_flow).all(1)).sum())
            raise ValueError(f"flow: {bad} of {len(region_flow)} movable points have a "
                             "non-finite flow (NaN or inf)")
    return MovableRegion(region_pts, region_normals, region_flow, g)


class DirectionEstimator(ABC):
    """estimate(points, normals, movable_mask, flow, grasp_point) -> (direction, info).

    `flow_source` says which flow the caller must pass: "network" (a flow net's prediction),
    "ground_truth" (the dataset's flow) or None (the flow is not used).
    """

    name: str = ""
    flow_source: str | None = None

    @abstractmethod
    def estimate(self, points, normals, movable_mask, flow, grasp_point) -> DirectionEstimate:
        """Interaction direction at grasp_point for one movable part."""

    def estimate_many(self, points, normals, movable_mask, flow, grasp_points
                      ) -> list[DirectionEstimate]:
        """The directions at several grasp points (G, 3) of one part; estimators whose work
        does not depend on the grasp point do it once."""
        return [self.estimate(points, normals, movable_mask, flow, g) for g in grasp_points]
