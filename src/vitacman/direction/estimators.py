"""Direction estimators: Vi-TacMan, the oracle, and the Normal-only and FlowBot3D baselines.

All work in the frame of their inputs (the camera frame in the pipeline) and return a unit
direction with an info dict (see `DirectionEstimate`).
"""

from __future__ import annotations

import numpy as np

from vitacman.direction.base import (
    DirectionEstimate,
    DirectionEstimator,
    grasp_vector,
    invalid,
    movable_region,
)
from vitacman.direction.samples import local_transform_samples
from vitacman.geometry import direction_at_point, fit_vmf, frechet_mean_s2, normalize

SIGN_FROM = (None, "mean_flow", "normals")  # VitacmanEstimator's sign variants


class VitacmanEstimator(DirectionEstimator):
    """Flow -> local Kabsch fits -> directions d_i at the grasp point -> vMF -> d* (Fréchet mean).

    k: neighbourhood size of each local fit; max_samples: number of transform samples (None:
    one per movable point); min_flow: flows shorter than this (metres) count as no motion;
    sign_from: a variant, not the paper's rule (None: the paper's): d* is turned round when it
    points against the part's mean flow (`mean_flow`: the mean of a rigid part's flow is its
    motion at the centroid, so it is on the side every point of a front moves to) or against
    its mean surface normal (`normals`: a front's points move out of its face, so a door,
    drawer or lid opens on the side its normals face; the normals as the net sees them,
    oriented towards the camera).
    info: kappa, n_points, n_samples, n_valid, samples (n_valid, 3) of the directions d_i,
    flipped (whether the variant turned d* round).
    """

    name = "vitacman"
    flow_source = "network"

    def __init__(
        self,
        k: int = 16,
        max_samples: int | None = None,
        seed: int = 0,
        kappa_estimator: str = "stein",
        mean_estimator: str = "frechet",
        min_flow: float = 1e-9,
        sign_from: str | None = None,
    ) -> None:
        if k < 3:
            raise ValueError(f"{self.name}: k must be >= 3 for a rigid fit, got {k}")
        if max_samples is not None and max_samples < 1:
            raise ValueError(f"{self.name}: max_samples must be >= 1 or None, got {max_samples}")
        self.k, self.max_samples, self.seed = k, max_samples, seed
        self.kappa_estimator, self.mean_estimator = kappa_estimator, mean_estimator
        if sign_from not in SIGN_FROM:
            raise ValueError(f"{self.name}: sign_from must be one of {SIGN_FROM}, got "
                             f"{sign_from!r}")
        self.min_flow = min_flow
        self.sign_from = sign_from

    def estimate(self, points, normals, movable_mask, flow, grasp_point) -> DirectionEstimate:
        return self.estimate_many(points, normals, movable_mask, flow, [grasp_point])[0]

    def estimate_many(self, points, normals, movable_mask, flow, grasp_points,
                      neighbours: np.ndarray | None = None) -> list[DirectionEstimate]:
        """The local fits are made once; each grasp point gets its directions and vMF fit.
        neighbours: `knn_indices` of the movable points (points[movable_mask]) at some
        K >= k, nearest first, when a caller shares one search among estimators."""
        grasps = [grasp_vector(g) for g in grasp_points]
        region = movable_region(points, normals, movable_mask, flow, grasps[0],
                                need_normals=self.sign_from == "normals", need_flow=True)
        n = len(region.points)
        if n < 3:
            return [invalid(f"the movable part has {n} point(s); a rigid fit needs >= 3",
                            n_points=n)] * len(grasps)
        if np.linalg.norm(region.flow, axis=1).max() < self.min_flow:
            return [invalid("the flow is zero on the movable part: no motion to fit",
                            n_points=n)] * len(grasps)
        samples = local_transform_samples(region.points, region.flow, self.k, self.max_samples,
                                          np.random.default_rng(self.seed), neighbours)
        side = None  # the side d* must lie on (sign_from), as a vector
        if self.sign_from == "mean_flow":
            side = region.flow.mean(0)
        elif self.sign_from == "normals":
            unit, ok = normalize(region.normals)
            side = unit[ok].sum(0)
        return [self._at(samples, g, n, side) for g in grasps]

    def _at(self, samples, grasp_point: np.ndarray, n: int, side: np.ndarray | None
            ) -> DirectionEstimate:
        """The estimate at one grasp point (3,) from the part's transform samples; turned
        round when it points against `side` (3,) (None: never)."""
        dirs, moves = direction_at_point(samples.R, samples.t, grasp_point)
        ok = samples.valid & moves
        stats = {"n_points": n, "n_samples": len(ok), "n_valid": int(ok.sum())}
        if not ok.any():
            return invalid("no local fit is valid (degenerate neighbourhoods or no motion at "
                           "the grasp point)", **stats)
        vmf = fit_vmf(dirs[ok], kappa_estimator=self.kappa_estimator,
                      mean_estimator=self.mean_estimator)
        if not vmf.valid:
            return invalid("the direction samples have no unique mean (antipodal or balanced)",
                           **stats)
        flipped = bool(side is not None and np.dot(vmf.mu, side) < 0)
        return DirectionEstimate(
            -vmf.mu if flipped else vmf.mu,
            {"valid": True, "reason": "", "kappa": float(vmf.kappa), "samples": dirs[ok],
             "flipped": flipped, **stats}
        )


class OracleEstimator(VitacmanEstimator):
    """The Vi-TacMan estimator fed the ground-truth flow: the upper bound of the estimator."""

    name = "oracle"
    flow_source = "ground_truth"


class NormalOnlyEstimator(DirectionEstimator):
    """Learning-free baseline: the Fréchet mean of the movable region's surface normals.

    Normals of zero length or non-finite are ignored. The direction does not depend on the
    grasp point (a direction translates unchanged).
    """

    name = "normal_only"
    flow_source = None

    def estimate(self, points, normals, movable_mask, flow, grasp_point) -> DirectionEstimate:
        region = movable_region(points, normals, movable_mask, None, grasp_point,
                                need_normals=True, need_flow=False)
        unit, ok = normalize(region.normals)
        if not ok.any():
            return invalid("no valid normal on the movable part", n_points=len(unit))
        mean = frechet_mean_s2(unit[ok])
        if not mean.valid:
            return invalid("the normals have no unique Fréchet mean", n_points=len(unit))
        return DirectionEstimate(mean.mean, {"valid": True, "reason": "",
                                             "n_points": len(unit), "n_valid": int(ok.sum())})


class FlowBot3DEstimator(DirectionEstimator):
    """FlowBot3D's rule: the flow vector at the point of largest flow magnitude, taken as the
    direction at the grasp point (a pure translation of the vector). info: source_point."""

    name = "flowbot3d"
    flow_source = "network"

    def __init__(self, min_flow: float = 1e-9) -> None:
        self.min_flow = min_flow

    def estimate(self, points, normals, movable_mask, flow, grasp_point) -> DirectionEstimate:
        region = movable_region(points, normals, movable_mask, flow, grasp_point,
                                need_normals=False, need_flow=True)
        magnitude = np.linalg.norm(region.flow, axis=1)
        best = int(magnitude.argmax())
        if magnitude[best] < self.min_flow:
            return invalid("the flow is zero on the movable part", n_points=len(magnitude))
        return DirectionEstimate(region.flow[best] / magnitude[best], {
            "valid": True, "reason": "", "n_points": len(magnitude),
            "source_point": region.points[best], "max_flow": float(magnitude[best]),
        })


ESTIMATORS: dict[str, type[DirectionEstimator]] = {
    cls.name: cls
    for cls in (VitacmanEstimator, OracleEstimator, NormalOnlyEstimator, FlowBot3DEstimator)
}


def build_estimator(name: str, **params) -> DirectionEstimator:
    """The estimator registered under `name` ("vitacman", "oracle", "normal_only", "flowbot3d")."""
    if name not in ESTIMATORS:
        raise ValueError(f"unknown direction estimator {name!r}; known: {sorted(ESTIMATORS)}")
    return ESTIMATORS[name](**params)
