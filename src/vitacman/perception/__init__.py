"""Perception: part masks from detection boxes, holdable/movable pairing, grasp selection on the
holdable region (parallel-jaw gripper) and the inference pipeline on an RGB-D frame."""

from vitacman.perception.detections import HOLDABLE, LABEL_NAMES, MOVABLE, Detections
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
from vitacman.perception.infer import format_summary, run_from_config
from vitacman.perception.masks import (
    GroundTruthDetector,
    GroundTruthMasker,
    RegionMasker,
    Sam2Masker,
    fill_holes,
    ground_truth_detections,
    make_masker,
)
from vitacman.perception.outputs import write_outputs
from vitacman.perception.pairing import Pairing, PartPair, overlap_ratios, pair_parts
from vitacman.perception.pipeline import (
    DirectionStage,
    InferenceResult,
    PartResult,
    PipelineSettings,
    run_pipeline,
)

__all__ = [
    "Detections", "DirectionStage", "GraspResult", "GraspSettings", "GripperModel",
    "GroundTruthDetector", "GroundTruthMasker", "HOLDABLE", "InferenceResult", "LABEL_NAMES",
    "MOVABLE", "Pairing", "PartPair", "PartResult", "PipelineSettings", "RegionMasker",
    "Sam2Masker", "approach_frames", "export_gripper_ply", "fill_holes", "format_summary",
    "grasp_for_part",
    "gripper_mesh", "ground_truth_detections", "load_gripper_config", "make_masker",
    "normal_modes", "overlap_ratios", "pair_parts", "rotation_distance", "run_from_config",
    "run_pipeline", "select_grasp", "write_outputs", "write_ply",
]
