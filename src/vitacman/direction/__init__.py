"""Direction estimators behind one interface (Vi-TacMan and every baseline)."""

from vitacman.direction.base import DirectionEstimate, DirectionEstimator, MovableRegion
from vitacman.direction.estimators import (
    ESTIMATORS,
    FlowBot3DEstimator,
    NormalOnlyEstimator,
    OracleEstimator,
    VitacmanEstimator,
    build_estimator,
)
from vitacman.direction.samples import TransformSamples, local_transform_samples

__all__ = [
    "ESTIMATORS", "DirectionEstimate", "DirectionEstimator", "FlowBot3DEstimator",
    "MovableRegion", "NormalOnlyEstimator", "OracleEstimator", "TransformSamples",
    "VitacmanEstimator", "build_estimator", "local_transform_samples",
]
