"""Pure geometry (numpy or torch in, same out): SE(3), Kabsch, the sphere, vMF, cameras."""

from vitacman.geometry.articulation import (
    JOINT_TYPES,
    closed_limit,
    joint_direction,
    joint_transform,
)
from vitacman.geometry.camera import (
    Intrinsics,
    normals_from_depth,
    normals_from_points,
    project_points,
    unproject_depth,
)
from vitacman.geometry.crop import part_window
from vitacman.geometry.kabsch import (
    KabschResult,
    kabsch,
    kabsch_flow,
    kabsch_flow_neighbourhoods,
    rigid_fit,
)
from vitacman.geometry.neighbors import knn_indices
from vitacman.geometry.se3 import (
    apply_transform,
    axis_angle_to_matrix,
    direction_at_point,
    invert_transform,
    make_transform,
    skew,
)
from vitacman.geometry.sphere import (
    FrechetMean,
    exp_map,
    frechet_mean_s2,
    geodesic_distance,
    log_map,
    normalize,
)
from vitacman.geometry.vmf import (
    VonMisesFisher,
    fit_vmf,
    kappa_from_resultant,
    mean_resultant_length,
    sample_vmf,
    vmf_log_density,
)

__all__ = [
    "JOINT_TYPES", "FrechetMean", "Intrinsics", "KabschResult", "VonMisesFisher",
    "apply_transform", "axis_angle_to_matrix", "closed_limit", "direction_at_point", "exp_map",
    "fit_vmf",
    "frechet_mean_s2", "geodesic_distance", "invert_transform", "joint_direction",
    "joint_transform", "kabsch", "kabsch_flow", "kabsch_flow_neighbourhoods",
    "kappa_from_resultant", "knn_indices", "log_map",
    "make_transform", "mean_resultant_length", "normalize", "normals_from_depth",
    "normals_from_points", "part_window", "project_points", "rigid_fit", "sample_vmf", "skew",
    "unproject_depth", "vmf_log_density",
]
