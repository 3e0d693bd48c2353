"""One rendered view as a training sample: images, points, labels and ground-truth flow.

Every array follows the view-sample contract of DESIGN.md (OpenCV camera frame, metres).
Ground-truth flow of part k comes from the change of every link's pose when joint k alone is
opened by `flow_delta` (SAPIEN's forward kinematics), never from differencing renders.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vitacman.data.schema import semantic_array
from vitacman.geometry import normals_from_points
from vitacman.sim.scene import ArticulatedScene

JOINT_CODES = {"revolute": 0, "prismatic": 1}


@dataclass(frozen=True)
class ViewSettings:
    """max_points: points kept per view (uniform subsample of pixels with a valid normal);
    min_visible_points: a view is skipped unless some movable part has this many;
    flow_delta_revolute (rad) / flow_delta_prismatic (m): the opening perturbation;
    edge_threshold: relative depth jump that invalidates a normal."""

    max_points: int = 16384
    min_visible_points: int = 200
    flow_delta_revolute: float = 0.02
    flow_delta_prismatic: float = 0.02
    edge_threshold: float = 0.05


def opening_step(q: float, lower: float, upper: float, delta: float) -> tuple[int, float]:
    """(sign, step) opening the joint towards its farther limit, by at most that distance."""
    sign = 1 if upper - q >= q - lower else -1
    room = (upper - q) if sign > 0 else (q - lower)
    return sign, float(min(delta, max(room, 0.0)))


def render_view(scene: ArticulatedScene, qpos: np.ndarray, T_world_cam: np.ndarray,
                rng: np.random.Generator, settings: ViewSettings) -> tuple[dict | None, str]:
    """Render one view at joint state qpos (K,) -> (sample, "") or (None, skip reason)."""
    model = scene.model
    scene.set_qpos(np.zeros(len(qpos)))
    poses_zero = scene.link_poses()
    scene.set_qpos(qpos)
    poses = scene.link_poses()
    inv_poses = {name: np.linalg.inv(T) for name, T in poses.items()}
    frame = scene.render(T_world_cam)
    movable_image, holdable_image = scene.part_images(frame["entity"])
    normals, normal_ok = normals_from_points(frame["points_cam"], frame["depth"] > 0,
                                             settings.edge_threshold)
    usable = normal_ok & (frame["entity"] > 0)
    k_parts = len(model.movable_parts)
    visible = np.array([int((usable & (movable_image == k)).sum()) for k in range(1, k_parts + 1)],
                       dtype=np.int32)
    if k_parts == 0 or visible.max() < settings.min_visible_points:
        return None, "no movable part visible"

    v, u = np.nonzero(usable)
    if len(v) > settings.max_points:
        keep = np.sort(rng.choice(len(v), settings.max_points, replace=False))
        v, u = v[keep], u[keep]
    points = frame["points_cam"][v, u].astype(np.float64)
    T_cam_world = np.linalg.inv(T_world_cam)
    points_world = points @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
    link_of_point = np.array([scene.link_of_id.get(int(e), "") for e in frame["entity"][v, u]])

    flows = np.zeros((k_parts, len(v), 3), dtype=np.float32)
    axes = np.zeros((k_parts, 3), dtype=np.float32)
    origins = np.zeros((k_parts, 3), dtype=np.float32)
    signs = np.zeros(k_parts, dtype=np.int8)
    deltas = np.zeros(k_parts, dtype=np.float32)
    for i, part in enumerate(model.movable_parts):
        nominal = (settings.flow_delta_revolute if part.joint_type == "revolute"
                   else settings.flow_delta_prismatic)
        sign, step = opening_step(float(qpos[i]), part.lower, part.upper, nominal)
        signs[i], deltas[i] = sign, step
        opened = np.array(qpos, dtype=np.float64)
        opened[i] += sign * step
        scene.set_qpos(opened)
        moved = scene.link_poses()
        for name in np.unique(link_of_point):
            if not name:
                continue
            T = moved[name] @ inv_poses[name]  # world motion of this link
            if np.abs(T - np.eye(4)).max() < 1e-9:
                continue  # a link that does not move with joint k: exactly zero flow
            rows = link_of_point == name
            p = points_world[rows]
            flows[i, rows] = (p @ T[:3, :3].T + T[:3, 3] - p) @ T_cam_world[:3, :3].T
        # the joint's axis and origin now: the parent part's motion since q = 0 carries them
        parent = model.part(part.parent_part).link if part.parent_part else model.root_link
        T_parent = poses[parent] @ np.linalg.inv(poses_zero[parent])
        axis_world = T_parent[:3, :3] @ np.asarray(part.axis)
        origin_world = T_parent[:3, :3] @ np.asarray(part.origin) + T_parent[:3, 3]
        axes[i] = T_cam_world[:3, :3] @ axis_world
        origins[i] = T_cam_world[:3, :3] @ origin_world + T_cam_world[:3, 3]
    scene.set_qpos(qpos)

    return {
        "rgb": frame["rgb"],
        "depth": frame["depth"],
        "movable_image": movable_image,
        "holdable_image": holdable_image,
        "pixels": np.c_[v, u].astype(np.int32),
        "points": points.astype(np.float32),
        "colors": frame["rgb"][v, u],
        "normals": normals[v, u].astype(np.float32),
        "movable": movable_image[v, u],
        "holdable": holdable_image[v, u],
        "flows": flows,
        "joint_type": np.array([JOINT_CODES[p.joint_type] for p in model.movable_parts], np.int8),
        "joint_axis": axes,
        "joint_origin": origins,
        "open_sign": signs,
        "joint_limits": np.array([[p.lower, p.upper] for p in model.movable_parts], np.float32),
        "flow_delta": deltas,
        "qpos": np.asarray(qpos, dtype=np.float32),
        "visible_points": visible,
        "part_semantic": semantic_array(p.semantic for p in model.movable_parts),
        "intrinsics": frame["intrinsics"],
        "T_world_cam": T_world_cam.astype(np.float32),
    }, ""
