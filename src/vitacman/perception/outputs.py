"""The files `vitacman-infer` writes for one `InferenceResult`: the undistorted images, the
normal map, per-pair masks, `pairs.json`, `grasp_info.json`, `direction.json`, a coloured point
cloud with grippers and direction arrows (PLY) and an overlay PNG. Every file is written to a
temporary name, then renamed."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from vitacman.data._atomic import write_bytes_atomic, write_json_atomic
from vitacman.geometry import project_points, unproject_depth
from vitacman.perception.detections import LABEL_NAMES
from vitacman.perception.gripper import GripperModel, arrow_mesh, gripper_mesh, write_ply
from vitacman.perception.pipeline import FRAME, InferenceResult, PipelineSettings
from vitacman.perception.viewer import write_scene_html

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


def official_pose(T_cam_gripper: np.ndarray, finger_length: float) -> np.ndarray:
    """Our gripper pose (z approach, y closing, origin midway between the fingertips) as the
    authors' demo writes it: x the approach, y the closing axis, z = x cross y, origin a finger
    length back from the fingertips along the approach."""
    T = np.asarray(T_cam_gripper, np.float64)
    x, y = T[:3, 2], T[:3, 1]
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, y, np.cross(x, y)], axis=1)
    pose[:3, 3] = T[:3, 3] - finger_length * x
    return pose


def write_official_outputs(result: InferenceResult, out_dir: Path, gripper: GripperModel
                           ) -> dict[str, Path]:
    """The authors' demo's files, in its names and formats, into `out_dir`: holdable_bbox.json
    and movable_bbox.json ({"00000": [x1, y1, x2, y2] | null}, pixels of the undistorted colour
    image), holdable_mask/ and movable_mask/ (<key>.png, 0/255), grasp_info.json ({key:
    {"pose" 4x4, "width", "depth"} | null}; their gripper frame, `official_pose`) and
    direction.json ({key: [x, y, z] | null}), colour camera frame. Keys: our pairs in order,
    then the handles that paired with no part (movable null), as their pairing lists them."""
    det = result.detections
    rows = [(p.pair.holdable_index, p.pair.holdable_mask, p.pair.movable_index,
             p.pair.movable_mask, p) for p in result.parts]
    rows += [(i, det.masks[i], None, None, None) for i, _ in result.pairing.unpaired_holdables]
    for folder in ("holdable_mask", "movable_mask"):
        for stale in sorted((out_dir / folder).glob("*.png")):  # a rerun's fewer pairs
            stale.unlink()
    boxes = {"holdable": {}, "movable": {}}
    grasps, directions = {}, {}
    for n, (hold, hold_mask, mov, mov_mask, part) in enumerate(rows):
        key = f"{n:05d}"
        for name, index, mask in (("holdable", hold, hold_mask), ("movable", mov, mov_mask)):
            boxes[name][key] = None if index is None else _vec(det.boxes_xyxy[index])
            if mask is not None:
                _png(out_dir / f"{name}_mask" / f"{key}.png", mask.astype(np.uint8) * 255)
        grasp = part.grasp if part is not None else None
        grasps[key] = None if grasp is None else {
            "pose": official_pose(grasp.T_cam_gripper, gripper.finger_length).tolist(),
            "width": float(grasp.width), "depth": float(gripper.finger_length)}
        directions[key] = None if part is None else _vec(part.direction)
    return {"official_holdable_bbox": write_json_atomic(out_dir / "holdable_bbox.json",
                                                        boxes["holdable"]),
            "official_movable_bbox": write_json_atomic(out_dir / "movable_bbox.json",
                                                       boxes["movable"]),
            "official_grasp_info": write_json_atomic(out_dir / "grasp_info.json", grasps),
            "official_direction": write_json_atomic(out_dir / "direction.json", directions)}


def write_outputs(result: InferenceResult, out_dir: str | Path, gripper: GripperModel,
                  settings: PipelineSettings | None = None) -> dict[str, Path]:
    """Write every output into out_dir; returns {name: path}. Files (all in the colour camera
    frame): color.png, depth.png (registered sensor depth, 16-bit mm), depth_refined.png,
    normals.png, masks/pair_XX_{movable,holdable}.png, pairs.json (boxes, scores, mask files,
    overlaps, unpaired handles), grasp_info.json, direction.json, scene.ply, scene.html (an
    interactive 3-D view that opens offline), overlay.png; and the authors' demo's files in
    official/ (`write_official_outputs`).
    Mask files of an earlier run into the same folder are removed first, so that the masks on
    disk are those pairs.json lists."""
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

    for stale in sorted((out / "masks").glob("pair_*.png")):  # a rerun's fewer pairs
        stale.unlink()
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
    paths.update(write_official_outputs(result, out / "official", gripper))
    paths["scene"] = _scene_ply(out / "scene.ply", result, gripper, settings)
    paths["scene_html"] = write_scene_html(out / "scene.html", result, gripper,
                                           settings.arrow_length)
    paths["overlay"] = _png(out / "overlay.png", overlay_image(result, settings.arrow_length))
    return paths
