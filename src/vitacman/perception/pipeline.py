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
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from vitacman.capture import RGBDFrame
from vitacman.data._atomic import write_bytes_atomic, write_json_atomic
from vitacman.direction import DirectionEstimator, NormalOnlyEstimator
from vitacman.geometry import project_points, unproject_depth
from vitacman.perception.detections import LABEL_NAMES, Detections
from vitacman.perception.grasp import GraspResult, GraspSettings, select_grasp
from vitacman.perception.gripper import GripperModel, gripper_mesh, write_ply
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
               stage: DirectionStage) -> tuple[np.ndarray | None, str, np.ndarray, str, dict]:
    if grasp is not None:
        point, source = grasp.grasp_point, "grasp point"
    elif cloud.holdable.any():
        point, source = cloud.points[cloud.holdable].mean(0), "handle centroid (no grasp)"
    else:
        point, source = cloud.points[cloud.movable].mean(0), "movable centroid (no handle)"
    try:
        flow = None if stage.flow is None else stage.flow(cloud, pair)
        direction, info = stage.estimator.estimate(cloud.points, cloud.normals, cloud.movable,
                                                   flow, point)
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
    detections = detector.predict(frame.rgb)
    if tuple(detections.image_size) != frame.depth.shape:
        raise ValueError(f"the detector returned detections for an image of size "
                         f"{tuple(detections.image_size)}, the frame is {frame.depth.shape}")
    detections = masker(frame.rgb, frame.depth, detections)
    pairing = pair_parts(detections, settings.min_pair_ratio)
    points_image, _ = unproject_depth(frame.depth.astype(np.float64), frame.intrinsics.K)
    reach = gripper.finger_length + gripper.palm_depth + gripper.max_opening
    parts = []
    for pair in pairing.pairs:  # one grasp search and one estimate per part
        cloud = part_cloud(frame, points_image, pair, reach, settings.max_points)
        if cloud is None:
            why = "no pixel of the part's mask has a depth and a normal"
            parts.append(PartResult(pair, None, why, None, why))
            continue
        grasp, grasp_reason = _grasp(cloud, gripper, home_orientation, grasp_settings)
        d, d_reason, point, source, info = _direction(cloud, pair, grasp, direction)
        parts.append(PartResult(pair, grasp, grasp_reason, d, d_reason, point, source, info,
                                len(cloud.points)))
    return InferenceResult(frame, detections, pairing, parts, direction_source=direction.source,
                           estimator=direction.estimator.name)


# ---------------------------------------------------------------------------------- outputs
_PALETTE = np.array([[230, 25, 75], [60, 180, 75], [0, 130, 200], [245, 130, 48],
                     [145, 30, 180], [70, 240, 240], [240, 50, 230], [210, 245, 60]], np.uint8)


def _png(path: Path, image: np.ndarray) -> Path:
    image = np.asarray(image)
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise ValueError(f"{path}: could not encode the image")
    return write_bytes_atomic(path, data.tobytes())


def _depth_png(path: Path, depth_m: np.ndarray) -> Path:
    """16-bit PNG in millimetres, 0 = none (the capture's own depth format)."""
    mm = np.where(np.isfinite(depth_m) & (depth_m > 0), np.round(depth_m * 1000.0), 0)
    return _png(path, np.clip(mm, 0, np.iinfo(np.uint16).max).astype(np.uint16))


def normal_map_image(normals: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8: camera-frame normals mapped (n + 1) / 2 to RGB, black where invalid."""
    image = np.clip((np.asarray(normals) + 1.0) * 127.5 + 0.5, 0, 255).astype(np.uint8)
    return np.where(valid[..., None], image, 0).astype(np.uint8)


def arrow_mesh(start: np.ndarray, direction: np.ndarray, length: float,
               radius: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A square-shaft arrow from `start` along the unit `direction`: vertices (13, 3), faces
    (16, 3), in the frame of its inputs; shaft 75% of the length, a pyramid head."""
    d = np.asarray(direction, np.float64)
    radius = 0.03 * length if radius is None else radius
    helper = np.eye(3)[int(np.argmin(np.abs(d)))]
    a = np.cross(d, helper)
    a /= np.linalg.norm(a)
    b = np.cross(d, a)
    square = np.array([a + b, b - a, -a - b, a - b])
    shaft = 0.75 * length
    verts = np.concatenate([square * radius, square * radius + shaft * d,
                            square * 2.5 * radius + shaft * d, [length * d]]) + start
    faces = [[0, 2, 1], [0, 3, 2]]  # the shaft's back cap
    for i in range(4):
        j = (i + 1) % 4
        faces += [[i, j, 4 + j], [i, 4 + j, 4 + i], [8 + i, 8 + j, 12]]
    faces += [[8, 9, 10], [8, 10, 11]]  # the head's base
    return verts, np.array(faces)


def overlay_image(result: InferenceResult, arrow_length: float) -> np.ndarray:
    """The colour image with each pair's masks (handle darker), boxes, grasp point and closing
    axis, and its direction projected from the point where it was estimated."""
    frame = result.frame
    image = frame.rgb.astype(np.float32)
    for i, part in enumerate(result.parts):
        colour = _PALETTE[i % len(_PALETTE)].astype(np.float32)
        m = part.pair.movable_mask
        image[m] = 0.55 * image[m] + 0.45 * colour
        if part.pair.holdable_mask is not None:
            hm = part.pair.holdable_mask
            image[hm] = 0.3 * image[hm] + 0.7 * colour * 0.55
    image = np.clip(image, 0, 255).astype(np.uint8)
    K = frame.intrinsics.K
    for i, part in enumerate(result.parts):
        colour = tuple(int(c) for c in _PALETTE[i % len(_PALETTE)])
        x0, y0, x1, y1 = result.detections.boxes_xyxy[part.pair.movable_index]
        cv2.rectangle(image, (int(x0), int(y0)), (int(x1) - 1, int(y1) - 1), colour, 1)
        cv2.putText(image, str(i), (int(x0) + 2, int(y0) + 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    colour, 1, cv2.LINE_AA)
        if part.grasp is not None:
            g, y_axis, w = part.grasp.grasp_point, part.grasp.T_cam_gripper[:3, 1], part.grasp.width
            ends = project_points(np.stack([g - 0.5 * w * y_axis, g + 0.5 * w * y_axis]), K)
            cv2.line(image, *(tuple(int(round(c)) for c in e) for e in ends), (255, 255, 255), 2)
        if part.direction_point is not None:
            uv = project_points(part.direction_point[None], K)[0]
            centre = tuple(int(round(c)) for c in uv)
            cv2.circle(image, centre, 4, (255, 255, 255), -1)
            cv2.circle(image, centre, 4, colour, 1)
            if part.direction is not None:
                tip = project_points((part.direction_point + arrow_length * part.direction)[None],
                                     K)[0]
                cv2.arrowedLine(image, centre, tuple(int(round(c)) for c in tip), (255, 255, 0),
                                2, cv2.LINE_AA, tipLength=0.25)
    return image


def _scene_ply(path: Path, result: InferenceResult, gripper: GripperModel,
               settings: PipelineSettings) -> Path:
    """Coloured cloud (every `ply_stride`-th pixel with depth), the grasps' gripper meshes and
    the direction arrows (yellow), one PLY in the colour camera frame."""
    frame = result.frame
    s = max(1, int(settings.ply_stride))
    points, valid = unproject_depth(frame.depth[::s, ::s].astype(np.float64),
                                    frame.intrinsics.K * np.array([[1 / s], [1 / s], [1]]))
    verts, colors, faces = [points[valid]], [frame.rgb[::s, ::s][valid]], []
    n = len(verts[0])
    for part in result.parts:
        meshes = []
        if part.grasp is not None:
            meshes.append(gripper_mesh(gripper, part.grasp.width, part.grasp.T_cam_gripper))
        if part.direction is not None:
            v, f = arrow_mesh(part.direction_point, part.direction, settings.arrow_length)
            meshes.append((v, f, np.tile([255, 255, 0], (len(v), 1))))
        for v, f, c in meshes:
            verts.append(v)
            colors.append(c)
            faces.append(f + n)
            n += len(v)
    return write_ply(path, np.concatenate(verts), np.concatenate(faces) if faces else None,
                     np.concatenate(colors).astype(np.uint8))


def _vec(x) -> list | None:
    return None if x is None else [float(v) for v in np.asarray(x).ravel()]


def write_outputs(result: InferenceResult, out_dir: str | Path, gripper: GripperModel,
                  settings: PipelineSettings | None = None) -> dict[str, Path]:
    """Write every output into out_dir; returns {name: path}. Files (all in the colour camera
    frame): color.png, depth.png (registered sensor depth, 16-bit mm), depth_refined.png,
    normals.png, masks/pair_XX_{movable,holdable}.png, pairs.json (boxes, scores, mask files,
    overlaps, unpaired handles), grasp_info.json, direction.json, scene.ply, overlay.png."""
    settings = settings or PipelineSettings()
    out = Path(out_dir)
    frame, det = result.frame, result.detections
    sensor = frame.sensor_depth if frame.sensor_depth is not None else frame.depth
    paths = {"color": _png(out / "color.png", frame.rgb),
             "depth": _depth_png(out / "depth.png", sensor),
             "depth_refined": _depth_png(out / "depth_refined.png", frame.depth),
             "normals": _png(out / "normals.png",
                             normal_map_image(frame.normals, frame.normals_valid))}

    def detection(i: int | None) -> dict | None:
        if i is None:
            return None
        return {"index": i, "label": LABEL_NAMES[int(det.labels[i])],
                "box_xyxy": _vec(det.boxes_xyxy[i]), "score": float(det.scores[i]),
                "mask_pixels": int(det.masks[i].sum())}

    pairs, grasps, directions = [], [], []
    for i, part in enumerate(result.parts):
        p = part.pair
        entry = {"pair": i, "movable": detection(p.movable_index),
                 "holdable": detection(p.holdable_index), "overlap": p.overlap,
                 "movable_mask": f"masks/pair_{i:02d}_movable.png", "holdable_mask": None}
        _png(out / entry["movable_mask"], p.movable_mask.astype(np.uint8) * 255)
        if p.holdable_mask is not None:
            entry["holdable_mask"] = f"masks/pair_{i:02d}_holdable.png"
            _png(out / entry["holdable_mask"], p.holdable_mask.astype(np.uint8) * 255)
        pairs.append(entry)
        g = part.grasp
        grasps.append({"pair": i, "grasp": None if g is None else {
            "T_cam_gripper": np.asarray(g.T_cam_gripper).tolist(), "width": float(g.width),
            "depth": float(g.depth), "grasp_point": _vec(g.grasp_point),
            "approach": _vec(g.approach)}, "reason": part.grasp_reason})
        directions.append({"pair": i, "direction": _vec(part.direction),
                           "reason": part.direction_reason, "point": _vec(part.direction_point),
                           "point_source": part.point_source, **part.direction_info})
    paths["pairs"] = write_json_atomic(out / "pairs.json", {
        "frame": "pixels of the undistorted colour image", "mask_stage": result.mask_stage,
        "pairs": pairs, "unpaired_holdables": [
            {**detection(i), "reason": why} for i, why in result.pairing.unpaired_holdables]})
    paths["grasp_info"] = write_json_atomic(out / "grasp_info.json", {
        "frame": FRAME, "gripper_frame": "z approach (into the surface), y closing axis, "
        "origin midway between the fingertips; origin = grasp_point + depth * approach",
        "pairs": grasps})
    paths["direction"] = write_json_atomic(out / "direction.json", {
        "frame": FRAME, "estimator": result.estimator, "source": result.direction_source,
        "pairs": directions})
    paths["scene"] = _scene_ply(out / "scene.ply", result, gripper, settings)
    paths["overlay"] = _png(out / "overlay.png", overlay_image(result, settings.arrow_length))
    return paths


# ----------------------------------------------------------------------------------- config
def make_detector(cfg: Mapping, ground_truth=None):
    """The detector of the `detector` config group: learned (a `vitacman-train model=detector`
    checkpoint) or ground_truth (a synthetic capture's part-id images)."""
    name = cfg.get("name", "learned")
    if name == "ground_truth":
        from vitacman.perception.masks import GroundTruthDetector

        if ground_truth is None:
            raise ValueError("detector=ground_truth needs the capture's ground truth "
                             "(capture.ground_truth=.../ground_truth.json)")
        return GroundTruthDetector(ground_truth.movable_ids, ground_truth.holdable_ids,
                                   int(cfg.get("min_pixels", 1)))
    if name != "learned":
        raise ValueError(f"unknown detector {name!r}; known: learned, ground_truth")
    if not cfg.get("checkpoint"):
        raise ValueError("no detector checkpoint: pass detector.checkpoint=/path/to/best.ckpt "
                         "(vitacman-train model=detector), or detector=ground_truth with "
                         "capture.ground_truth=... for a synthetic capture")
    path = Path(cfg["checkpoint"])
    if not path.is_file():
        raise FileNotFoundError(f"detector checkpoint {path} does not exist")
    from vitacman.models.detector import load_detector

    return load_detector(path, device=cfg.get("device", "cpu"))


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
    from vitacman.eval.methods import network_flow

    predict = network_flow(cfg["checkpoint"], cfg.get("model"), int(cfg.get("num_points", 8192)),
                           int(cfg.get("seed", 0)))

    def net_flow(cloud: PartCloud, pair: PartPair) -> np.ndarray:
        view = {"points": cloud.points.astype(np.float32),
                "normals": cloud.normals.astype(np.float32),
                "movable": cloud.movable.astype(np.int16)}
        return predict(view, 1).astype(np.float64)

    return DirectionStage(instantiate(cfg["estimator"]), net_flow,
                          f"{name} on the flow of {cfg['checkpoint']}")


def run_from_config(cfg, out_dir: str | Path) -> tuple[InferenceResult, dict[str, Path]]:
    """vitacman-infer: the composed `infer` config -> result and written files. Every stage
    is built before the capture is processed, so a bad setting fails fast."""
    from omegaconf import OmegaConf

    from vitacman.capture import CaptureError, frame_from_config
    from vitacman.capture.ground_truth import read_ground_truth
    from vitacman.config import CONF_DIR
    from vitacman.perception.grasp import load_gripper_config
    from vitacman.perception.masks import make_masker

    missing = [f"capture.{k}" for k in ("color", "depth", "camera")
               if OmegaConf.is_missing(cfg.capture, k)]
    if missing:
        raise ValueError(f"missing {', '.join(missing)}: pass capture.color=<colour image> "
                         "capture.depth=<16-bit depth PNG> capture.camera=<.ini or .json>")
    plain = {key: OmegaConf.to_container(cfg[key], resolve=True)
             for key in ("capture", "detector", "mask", "direction", "pipeline", "gripper")
             if cfg.get(key) is not None}
    capture = plain["capture"]
    truth = read_ground_truth(capture["ground_truth"]) if capture.get("ground_truth") else None
    gripper_cfg = plain.get("gripper") or OmegaConf.to_container(
        OmegaConf.load(CONF_DIR / "gripper" / "default.yaml"))
    gripper, grasp_settings, home = load_gripper_config(gripper_cfg)
    settings = PipelineSettings(**plain.get("pipeline", {}))
    masker, mask_stage = make_masker(plain["mask"], truth)
    stage = make_direction_stage(plain["direction"], truth, settings.ground_truth_flow_delta)
    detector = make_detector(plain["detector"], truth)

    frame = frame_from_config(capture)
    if truth is not None and truth.movable_ids.shape != frame.depth.shape:
        raise CaptureError(f"{capture['ground_truth']}: part-id images are "
                           f"{truth.movable_ids.shape[1]}x{truth.movable_ids.shape[0]}, the "
                           f"colour image {frame.depth.shape[1]}x{frame.depth.shape[0]}")
    result = run_pipeline(frame, detector, masker, stage, gripper, home, grasp_settings,
                          settings)
    result.mask_stage = mask_stage
    return result, write_outputs(result, out_dir, gripper, settings)


def format_summary(result: InferenceResult, paths: Mapping[str, Path]) -> str:
    """A few printable lines: per pair the grasp and direction, or why not."""
    lines = [f"{len(result.detections)} detections, {len(result.parts)} parts "
             f"(masks: {result.mask_stage}; direction: {result.direction_source})"]
    for i, part in enumerate(result.parts):
        g = (f"grasp width {1000 * part.grasp.width:.1f} mm" if part.grasp is not None
             else f"no grasp ({part.grasp_reason})")
        d = (f"direction {np.round(part.direction, 3).tolist()} at the {part.point_source}"
             if part.direction is not None else f"no direction ({part.direction_reason})")
        lines.append(f"  part {i}: {g}; {d}")
    for i, why in result.pairing.unpaired_holdables:
        lines.append(f"  handle {i} unpaired: {why}")
    lines.append(f"outputs in {Path(paths['overlay']).parent}")
    return "\n".join(lines)
