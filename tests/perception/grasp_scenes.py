"""Synthetic handle scenes for the grasp tests, ray-cast like a depth camera (independent of
the simulator): axis-aligned boxes and z-axis cylinders in an object frame, seen by a pinhole
camera at a pose T_obj_cam. The returned cloud is in the camera frame (OpenCV), with exact
face normals turned towards the camera, part labels and occlusion as a real view has them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Box:
    lo: tuple
    hi: tuple
    label: str  # "door" (movable), "handle" (holdable), "body" (fixed)


@dataclass
class Cylinder:  # axis along the object z axis
    centre: tuple  # (x, y)
    radius: float
    z0: float
    z1: float
    label: str


def _hit_box(o, d, box):
    lo, hi = np.asarray(box.lo, float), np.asarray(box.hi, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lo - o) / d, (hi - o) / d
    tn, tf = np.minimum(t1, t2), np.maximum(t1, t2)
    t_near, t_far = tn.max(1), tf.min(1)
    hit = (t_far >= t_near) & (t_near > 0)
    axis = tn.argmax(1)
    normal = np.zeros_like(d)
    normal[np.arange(len(d)), axis] = -np.sign(d[np.arange(len(d)), axis])
    return np.where(hit, t_near, np.inf), normal


def _hit_cylinder(o, d, cyl):
    cx, cy = cyl.centre
    px, py = o[:, 0] - cx, o[:, 1] - cy
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2 * (px * d[:, 0] + py * d[:, 1])
    c = px ** 2 + py ** 2 - cyl.radius ** 2
    disc = b ** 2 - 4 * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        t_side = (-b - np.sqrt(disc)) / (2 * a)
    z_side = o[:, 2] + t_side * d[:, 2]
    side_ok = (disc >= 0) & (t_side > 0) & (z_side >= cyl.z0) & (z_side <= cyl.z1)
    t = np.where(side_ok, t_side, np.inf)
    hit_p = o + t_side[:, None] * d
    normal = np.c_[(hit_p[:, 0] - cx) / cyl.radius, (hit_p[:, 1] - cy) / cyl.radius,
                   np.zeros(len(d))]
    for zc, nz in ((cyl.z0, -1.0), (cyl.z1, 1.0)):
        with np.errstate(invalid="ignore", divide="ignore"):
            tc = (zc - o[:, 2]) / d[:, 2]
        pc = o + tc[:, None] * d
        ok = (tc > 0) & ((pc[:, 0] - cx) ** 2 + (pc[:, 1] - cy) ** 2 <= cyl.radius ** 2) & (tc < t)
        t = np.where(ok, tc, t)
        normal[ok] = [0.0, 0.0, nz]
    return t, normal


def raycast(shapes, T_obj_cam=None, width=320, height=240, f=320.0):
    """Render shapes -> dict(points (N, 3) cam, normals (N, 3) cam facing the camera,
    labels (N,) str, and movable/holdable bool masks: door+handle / handle)."""
    T = np.eye(4) if T_obj_cam is None else np.asarray(T_obj_cam, float)
    u, v = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    dirs_cam = np.c_[(u.ravel() - width / 2) / f, (v.ravel() - height / 2) / f,
                     np.ones(u.size)]
    dirs_cam /= np.linalg.norm(dirs_cam, axis=1, keepdims=True)
    d = dirs_cam @ T[:3, :3].T
    o = np.broadcast_to(T[:3, 3], d.shape)
    best_t = np.full(len(d), np.inf)
    best_n = np.zeros_like(d)
    best_label = np.full(len(d), "", dtype=object)
    for shape in shapes:
        t, normal = (_hit_box if isinstance(shape, Box) else _hit_cylinder)(o, d, shape)
        closer = t < best_t
        best_t[closer], best_n[closer], best_label[closer] = t[closer], normal[closer], shape.label
    hit = np.isfinite(best_t)
    points = (best_t[hit, None] * dirs_cam[hit])
    normals = best_n[hit] @ T[:3, :3]  # object -> camera: R^T n
    flip = (normals * points).sum(1) > 0
    normals[flip] *= -1
    labels = best_label[hit].astype(str)
    return {"points": points, "normals": normals, "labels": labels,
            "movable": np.isin(labels, ["door", "handle"]), "holdable": labels == "handle"}


DOOR_Z = 0.8  # the door's front face in the object frame; handles stand off towards -z


def door(extra=()):
    """A 0.4 x 0.6 m door with the cabinet body behind and around it."""
    return [Box((-0.2, -0.3, DOOR_Z), (0.2, 0.3, DOOR_Z + 0.02), "door"),
            Box((-0.3, -0.4, DOOR_Z + 0.022), (0.3, 0.4, DOOR_Z + 0.3), "body"), *extra]


def bar_handle(thickness=0.015, length=0.16, standoff=0.035, along="y", offset=(0.05, 0.0)):
    """A square bar of `thickness` standing `standoff` off the door on two posts."""
    ox, oy = offset
    a = 0 if along == "x" else 1
    c = 1 - a
    zf, zb = DOOR_Z - standoff - thickness, DOOR_Z - standoff

    def box(lo_a, hi_a, lo_c, hi_c, z0, z1):
        lo, hi = [0.0, 0.0, z0], [0.0, 0.0, z1]
        lo[a], hi[a], lo[c], hi[c] = lo_a, hi_a, lo_c, hi_c
        lo[0] += ox
        hi[0] += ox
        lo[1] += oy
        hi[1] += oy
        return Box(tuple(lo), tuple(hi), "handle")

    h = thickness / 2
    return [box(-length / 2, length / 2, -h, h, zf, zb),
            box(-length / 2, -length / 2 + thickness, -h, h, zb, DOOR_Z),
            box(length / 2 - thickness, length / 2, -h, h, zb, DOOR_Z)]


def knob(radius=0.018, cap=0.02, stem=0.015, stem_radius=0.006, centre=(0.05, 0.0)):
    return [Cylinder(centre, stem_radius, DOOR_Z - stem, DOOR_Z, "handle"),
            Cylinder(centre, radius, DOOR_Z - stem - cap, DOOR_Z - stem, "handle")]


def points_in_boxes(points_cam, T_cam_gripper, boxes, margin):
    """Brute-force reference: bool (N,) of points inside any box (lo, hi) of the gripper frame,
    grown by margin."""
    T_inv = np.linalg.inv(T_cam_gripper)
    q = points_cam @ T_inv[:3, :3].T + T_inv[:3, 3]
    inside = np.zeros(len(q), bool)
    for lo, hi in boxes:
        inside |= ((q >= lo - margin) & (q <= hi + margin)).all(1)
    return inside
