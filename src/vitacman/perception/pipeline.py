"""The back half of `vitacman-infer`: a processed RGB-D frame -> detections -> masks -> pairs ->
per pair a grasp on the handle and an interaction direction -> files in the run directory.

Frames: everything is in the undistorted colour camera frame (OpenCV: x right, y down,
z forward; metres), the frame of `vitacman.capture.RGBDFrame`; pixels are (u, v) of its image.

Per pair: the part's cloud is the frame's pixels with depth and a normal inside the part's
box grown by the gripper's reach at the part's depth (collisions need the surroundings), at
most `max_points` of them (a regular pixel stride). The grasp is `select_grasp` on the
handle; a part without a handle, or whose handle admits no grasp, gets none and the reason.
The direction is estimated at the grasp point, else at the handle's centroid, else at the
part's centroid (the JSON says which); a part without a direction gets null and the reason.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vitacman.capture import RGBDFrame
from vitacman.direction import DirectionEstimator, NormalOnlyEstimator
from vitacman.geometry import unproject_depth
from vitacman.perception.detections import Detections
from vitacman.perception.grasp import GraspResult, GraspSettings, select_grasp
from vitacman.perception.gripper import GripperModel
from vitacman.perception.masks import box_of_mask
from vitacman.perception.pairing import Pairing, PartPair, pair_parts

FRAME = "undistorted colour camera (OpenCV: x right, y down, z forward), metres"


@dataclass(frozen=True)
class PartCloud:
    """One pair's cloud: points, normals (N, 3) camera frame, pixels (N, 2) as (u, v),
    movable (N,) bool (the part, handle included) and holdable (N,) bool (its handle)."""

    points: np.ndarray
    normals: np.ndarray
    pixels: np.ndarray
    movable: np.ndarray
    holdable: np.ndarray


# flow(cloud, pair) -> (N, 3) flow of the cloud's points when the pair's part opens
FlowSource = Callable[[PartCloud, PartPair], np.ndarray]


@dataclass(frozen=True)
class DirectionStage:
    """The estimator, the flow it is fed (None for flow-free estimators) and a description of
    where the direction comes from (written to direction.json)."""

    estimator: DirectionEstimator
    flow: FlowSource | None = None
    source: str = ""


@dataclass(frozen=True)
class PipelineSettings:
    """min_pair_ratio: pairing's accepted handle overlap; max_points: per-pair cloud cap;
    ply_stride: pixel stride of the scene PLY's cloud; arrow_length: metres, the direction
    arrows in the PLY and overlay; ground_truth_flow_delta: the opening (rad or m) of the
    ground-truth flow fed to the oracle on synthetic captures."""

    min_pair_ratio: float = 0.8
    max_points: int = 60000
    ply_stride: int = 2
    arrow_length: float = 0.1
    ground_truth_flow_delta: float = 0.02


@dataclass
class PartResult:
    """The grasp (None with `grasp_reason`) and direction (None with `direction_reason`) of one
    pair; direction_point: where the direction was estimated and point_source what it is."""

    pair: PartPair
    grasp: GraspResult | None
    grasp_reason: str
    direction: np.ndarray | None
    direction_reason: str
    direction_point: np.ndarray | None = None
    point_source: str = ""
    direction_info: dict = field(default_factory=dict)
    n_points: int = 0


@dataclass
class InferenceResult:
    frame: RGBDFrame
    detections: Detections
    pairing: Pairing
    parts: list[PartResult]
    mask_stage: str = ""
    direction_source: str = ""
    estimator: str = ""
    recipe: list[str] = field(default_factory=list)  # direction.key=value a recipe set
    # wall seconds of each stage (capture, refine, detect, masks, pairing, grasp, flow,
    # estimator, outputs; per-part stages summed over the parts)
    seconds: dict[str, float] = field(default_factory=dict)


class Clock:
    """`with clock(name):` adds the block's wall seconds to `seconds[name]`."""

    def __init__(self, seconds: dict[str, float]):
        self.seconds = seconds

    @contextmanager
    def __call__(self, name: str):
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - start


# -------------------------------------------------------------------------------- per part
def part_cloud(frame: RGBDFrame, points_image: np.ndarray, pair: PartPair, reach: float,
               max_points: int) -> PartCloud | None:
    """The pair's cloud (see the module docstring); None when the part has no depth."""
    movable = pair.movable_mask | (pair.holdable_mask if pair.holdable_mask is not None else False)
    usable = (frame.depth > 0) & frame.normals_valid
    on_part = usable & movable
    if not on_part.any():
        return None
    h, w = frame.depth.shape
    pad = int(math.ceil(frame.intrinsics.fx * reach / float(np.median(frame.depth[on_part]))))
    x0, y0, x1, y1 = box_of_mask(movable).astype(int)
    x0, y0, x1, y1 = max(x0 - pad, 0), max(y0 - pad, 0), min(x1 + pad, w), min(y1 + pad, h)
    window = np.zeros_like(usable)
    window[y0:y1, x0:x1] = True
    stride = max(1, math.ceil(math.sqrt((usable & window).sum() / max_points)))
    window[:] = False
    window[y0:y1:stride, x0:x1:stride] = True
    v, u = np.nonzero(usable & window)
    holdable = (pair.holdable_mask[v, u] if pair.holdable_mask is not None
                else np.zeros(len(v), bool))
    return PartCloud(points_image[v, u], frame.normals[v, u].astype(np.float64),
                     np.c_[u, v], movable[v, u], holdable)


def _grasp(cloud: PartCloud, gripper, home, settings) -> tuple[GraspResult | None, str]:
    if not cloud.holdable.any():
        return None, "no handle paired with this movable part: no holdable region to grasp"
    result = select_grasp(cloud.points, cloud.normals, cloud.movable, cloud.holdable, gripper,
                          home, settings)
    return (result, "") if result.valid else (None, result.reason)


def _direction(cloud: PartCloud, pair: PartPair, grasp: GraspResult | None,
               stage: DirectionStage, clock: Clock
               ) -> tuple[np.ndarray | None, str, np.ndarray, str, dict]:
    if grasp is not None:
        point, source = grasp.grasp_point, "grasp point"
    elif cloud.holdable.any():
        point, source = cloud.points[cloud.holdable].mean(0), "handle centroid (no grasp)"
    else:
        point, source = cloud.points[cloud.movable].mean(0), "movable centroid (no handle)"
    try:
        with clock("flow"):
            flow = None if stage.flow is None else stage.flow(cloud, pair)
        with clock("estimator"):
            direction, info = stage.estimator.estimate(cloud.points, cloud.normals,
                                                       cloud.movable, flow, point)
    except ValueError as err:
        return None, str(err), point, source, {}
    info = {k: v for k, v in info.items() if k in ("kappa", "n_points", "n_valid", "n_samples")}
    if not direction.any():
        return None, "the estimator returned no direction", point, source, info
    return np.asarray(direction, np.float64), "", point, source, info


def run_pipeline(frame: RGBDFrame, detector, masker, direction: DirectionStage,
                 gripper: GripperModel | None = None, home_orientation=None,
                 grasp_settings: GraspSettings | None = None,
                 settings: PipelineSettings | None = None) -> InferenceResult:
    """Detect, segment, pair, then grasp and estimate the direction of every pair.

    detector: `.predict(rgb) -> Detections`; masker: `(rgb, depth, detections) -> Detections`
    with masks (`vitacman.perception.masks`)."""
    settings = settings or PipelineSettings()
    gripper = gripper or GripperModel()
    seconds = dict.fromkeys(("detect", "masks", "pairing", "grasp", "flow", "estimator"), 0.0)
    clock = Clock(seconds)
    with clock("detect"):
        detections = detector.predict(frame.rgb)
    if tuple(detections.image_size) != frame.depth.shape:
        raise ValueError(f"the detector returned detections for an image of size "
                         f"{tuple(detections.image_size)}, the frame is {frame.depth.shape}")
    with clock("masks"):
        detections = masker(frame.rgb, frame.depth, detections)
    with clock("pairing"):
        pairing = pair_parts(detections, settings.min_pair_ratio)
        points_image, _ = unproject_depth(frame.depth.astype(np.float64), frame.intrinsics.K)
    reach = gripper.finger_length + gripper.palm_depth + gripper.max_opening
    parts = []
    for pair in pairing.pairs:  # one grasp search and one estimate per part
        with clock("grasp"):
            cloud = part_cloud(frame, points_image, pair, reach, settings.max_points)
        if cloud is None:
            why = "no pixel of the part's mask has a depth and a normal"
            parts.append(PartResult(pair, None, why, None, why))
            continue
        with clock("grasp"):
            grasp, grasp_reason = _grasp(cloud, gripper, home_orientation, grasp_settings)
        d, d_reason, point, source, info = _direction(cloud, pair, grasp, direction, clock)
        parts.append(PartResult(pair, grasp, grasp_reason, d, d_reason, point, source, info,
                                len(cloud.points)))
    return InferenceResult(frame, detections, pairing, parts, direction_source=direction.source,
                           estimator=direction.estimator.name, seconds=seconds)



# ----------------------------------------------------------------------------------- config
def official_detector(cfg: Mapping):
    """detector=official: the authors' two files (`vitacman.models.detector.official`)."""
    from vitacman.models.detector.official import (
        OfficialConfig,
        OfficialPredictor,
        load_official_detector,
    )

    files = {key: cfg.get(key) for key in ("checkpoint", "backbone_checkpoint")}
    if not all(files.values()):
        raise ValueError("detector=official needs detector.checkpoint=<vitl16_detr.pth> and "
                         "detector.backbone_checkpoint=<the DINOv3 ViT-L/16 file>")
    for key, path in files.items():
        if not Path(path).is_file():
            raise FileNotFoundError(f"detector.{key}: {path} does not exist")
    model = load_official_detector(files["checkpoint"], files["backbone_checkpoint"],
                                   OfficialConfig(**(cfg.get("architecture") or {})))
    return OfficialPredictor(model, cfg.get("device", "cpu"),
                             float(cfg.get("score_threshold", 0.1)),
                             float(cfg.get("nms_iou", 0.8)))


def make_detector(cfg: Mapping, ground_truth=None, camera_file=None):
    """The detector of the `detector` config group: learned (a `vitacman-train model=detector`
    checkpoint; with `handle_checkpoint` the two-stage detector, `cascade` its settings),
    official (the authors' released files),
    prompts (boxes from a file, in the pixels of the colour image of the capture whose camera
    file is `camera_file`) or ground_truth (a synthetic capture's part-id images)."""
    name = cfg.get("name", "learned")
    if name == "prompts":
        from vitacman.perception.prompts import PromptDetector

        if not cfg.get("prompts"):
            raise ValueError("detector=prompts needs detector.prompts=<boxes.json> (a JSON list "
                             "of {bbox: [x, y, w, h], category_id: 1 holdable | 2 movable})")
        from vitacman.capture import read_camera_file

        if camera_file is None:
            raise ValueError("detector=prompts needs the capture's camera file")
        camera = read_camera_file(camera_file)
        size = (camera.color.height, camera.color.width)
        return PromptDetector(cfg["prompts"], size, camera.color.K, camera.color_distortion)
    if name == "ground_truth":
        from vitacman.perception.masks import GroundTruthDetector

        if ground_truth is None:
            raise ValueError("detector=ground_truth needs the capture's ground truth "
                             "(capture.ground_truth=.../ground_truth.json)")
        return GroundTruthDetector(ground_truth.movable_ids, ground_truth.holdable_ids,
                                   int(cfg.get("min_pixels", 1)))
    if name == "official":
        return official_detector(cfg)
    if name != "learned":
        raise ValueError(f"unknown detector {name!r}; known: learned, official, prompts, "
                         "ground_truth")
    if not cfg.get("checkpoint"):
        raise ValueError("no detector checkpoint: pass detector.checkpoint=/path/to/best.ckpt "
                         "(vitacman-train model=detector), detector=prompts with "
                         "detector.prompts=<boxes.json>, or detector=ground_truth with "
                         "capture.ground_truth=... for a synthetic capture")
    path = Path(cfg["checkpoint"])
    if not path.is_file():
        raise FileNotFoundError(f"detector checkpoint {path} does not exist")
    device = cfg.get("device", "cpu")
    postprocess = ({} if cfg.get("hflip_tta") is None
                   else {"hflip_tta": bool(cfg["hflip_tta"])})
    if cfg.get("handle_checkpoint"):
        from vitacman.models.detector.cascade import load_cascade

        return load_cascade(path, Path(cfg["handle_checkpoint"]), device, postprocess,
                            settings=cfg.get("cascade"))
    from vitacman.models.detector import load_detector

    return load_detector(path, device, postprocess)


def make_direction_stage(cfg: Mapping, ground_truth=None, flow_delta: float = 0.02
                         ) -> DirectionStage:
    """The direction stage of a `method` config (conf/method/): its estimator on the flow of
    its flow-net checkpoint; without one, Normal-only (the source says so). flow_source
    ground_truth (the oracle) needs the capture's ground truth (flow of a `flow_delta` opening).
    """
    from hydra.utils import instantiate

    name, source = cfg.get("name", "?"), cfg.get("flow_source")
    if source is None:
        return DirectionStage(instantiate(cfg["estimator"]), None, f"{name} (no flow)")
    if source == "ground_truth":
        if ground_truth is None:
            raise ValueError(f"direction={name} uses the ground-truth flow: pass "
                             "capture.ground_truth=.../ground_truth.json (synthetic captures)")

        def gt_flow(cloud: PartCloud, pair: PartPair) -> np.ndarray:
            part = ground_truth.part_under(pair.movable_mask)
            flow = np.zeros_like(cloud.points)
            if part in ground_truth.joints:
                flow[cloud.movable] = ground_truth.flow(part, cloud.points[cloud.movable],
                                                        flow_delta)
            return flow

        return DirectionStage(instantiate(cfg["estimator"]), gt_flow,
                              f"{name} on the ground-truth flow of the synthetic capture")
    if source != "network":
        raise ValueError(f"direction={name}: flow_source must be network, ground_truth or "
                         f"null, got {source!r}")
    if not cfg.get("checkpoint"):
        return DirectionStage(NormalOnlyEstimator(), None,
                              f"normal_only: no flow-net checkpoint for {name} "
                              f"(direction.checkpoint=.../best.ckpt)")
    from vitacman.models.flow_predictor import network_flow

    predict = network_flow(cfg["checkpoint"], cfg.get("model"), cfg.get("num_points"),
                           int(cfg.get("seed", 0)), passes=int(cfg.get("passes", 1)))

    def net_flow(cloud: PartCloud, pair: PartPair) -> np.ndarray:
        view = {"points": cloud.points.astype(np.float32),
                "normals": cloud.normals.astype(np.float32),
                "movable": cloud.movable.astype(np.int16)}
        return predict(view, 1).astype(np.float64)

    return DirectionStage(instantiate(cfg["estimator"]), net_flow,
                          f"{name} on the flow of {cfg['checkpoint']}")
