"""Perception on point clouds: grasp selection on the holdable region (parallel-jaw gripper)."""

from vitacman.perception.grasp import (
    GraspResult,
    GraspSettings,
    approach_frames,
    grasp_for_part,
    load_gripper_config,
    normal_modes,
    rotation_distance,
    select_grasp,
)
from vitacman.perception.gripper import (
    GripperModel,
    export_gripper_ply,
    gripper_mesh,
    write_ply,
)

__all__ = [
    "GraspResult", "GraspSettings", "GripperModel", "approach_frames", "export_gripper_ply",
    "grasp_for_part", "gripper_mesh", "load_gripper_config", "normal_modes", "rotation_distance",
    "select_grasp", "write_ply",
]
