"""The parallel-jaw gripper model: finger and palm boxes in the gripper frame, and a PLY export.

Gripper frame (G), right-handed, metres:
  z  the approach axis (from the palm towards the fingertips, into the object surface);
  y  the closing axis (the fingers move along +-y);
  x  = y cross z (along the finger pads' height);
  origin midway between the two fingertips (the centre of the grasp).
At opening (width) w, finger s in {-1, +1} occupies x in [-h/2, h/2], s*y in [w/2, w/2 + t],
z in [-L, 0]; the palm occupies x in [-palm_height/2, palm_height/2],
y in [-palm_width/2, palm_width/2], z in [-L - palm_depth, -L]. The model is symmetric under
a rotation by pi about z: (x, y, z) -> (-x, -y, z) gives the same gripper.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from vitacman.geometry import apply_transform


@dataclass(frozen=True)
class GripperModel:
    """Geometry of a parallel-jaw gripper (metres). palm_width None: max_opening + 2 thickness."""

    finger_length: float = 0.05
    finger_thickness: float = 0.012
    finger_height: float = 0.025
    max_opening: float = 0.085
    palm_height: float = 0.04
    palm_depth: float = 0.03
    palm_width: float | None = None

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None and f.name == "palm_width":
                continue
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ValueError(f"GripperModel.{f.name} must be a positive number, got {value!r}")
        if self.palm_width is None:
            object.__setattr__(self, "palm_width",
                               float(self.max_opening + 2 * self.finger_thickness))

    def boxes(self, width: float) -> np.ndarray:
        """(3, 2, 3) [lower, upper] corners in the gripper frame: finger -y, finger +y, palm."""
        if not 0.0 <= width <= self.max_opening + 1e-12:
            raise ValueError(f"width {width} outside [0, max_opening={self.max_opening}]")
        h, t, L = self.finger_height / 2, self.finger_thickness, self.finger_length
        ph, pw, pd = self.palm_height / 2, self.palm_width / 2, self.palm_depth
        return np.array([
            [[-h, -width / 2 - t, -L], [h, -width / 2, 0.0]],
            [[-h, width / 2, -L], [h, width / 2 + t, 0.0]],
            [[-ph, -pw, -L - pd], [ph, pw, -L]],
        ])


_BOX_FACES = np.array([  # outward-facing triangles of a box with corners indexed by bits (x, y, z)
    [0, 3, 2], [0, 1, 3], [4, 7, 5], [4, 6, 7],  # x- , x+
    [0, 5, 1], [0, 4, 5], [2, 7, 6], [2, 3, 7],  # y- , y+
    [0, 6, 4], [0, 2, 6], [1, 7, 3], [1, 5, 7],  # z- , z+
])
_PART_COLORS = np.array([[220, 60, 60], [60, 120, 220], [160, 160, 160]], dtype=np.uint8)


def gripper_mesh(gripper: GripperModel, width: float,
                 T_cam_gripper: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangle mesh of the fingers and palm at a pose: vertices (24, 3) in the pose's target
    frame (camera frame for T_cam_gripper), faces (36, 3) outward-wound, colours (24, 3) uint8
    (finger -y red, finger +y blue, palm grey)."""
    boxes = gripper.boxes(width)
    bits = np.array([[(i >> 2) & 1, (i >> 1) & 1, i & 1] for i in range(8)])
    verts = np.concatenate([np.where(bits == 1, b[1], b[0]) for b in boxes])
    verts = apply_transform(np.asarray(T_cam_gripper, dtype=np.float64), verts)
    faces = np.concatenate([_BOX_FACES + 8 * k for k in range(3)])
    colors = np.repeat(_PART_COLORS, 8, axis=0)
    return verts, faces, colors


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


def write_ply(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray | None = None,
              colors: np.ndarray | None = None) -> Path:
    """Write an ASCII PLY (vertices, optional triangle faces and uint8 vertex colours)
    atomically: a temporary file in the same folder, then os.replace."""
    path = Path(path)
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    faces = np.zeros((0, 3), np.int64) if faces is None else np.asarray(faces).reshape(-1, 3)
    lines = ["ply", "format ascii 1.0", f"element vertex {len(vertices)}",
             "property float x", "property float y", "property float z"]
    if colors is not None:
        colors = np.asarray(colors, dtype=np.uint8).reshape(len(vertices), 3)
        lines += ["property uchar red", "property uchar green", "property uchar blue"]
    lines += [f"element face {len(faces)}", "property list uchar int vertex_indices",
              "end_header"]
    rows = [" ".join(f"{v:.6f}" for v in p) for p in vertices]
    if colors is not None:
        rows = [f"{r} {c[0]} {c[1]} {c[2]}" for r, c in zip(rows, colors, strict=True)]
    rows += [f"3 {a} {b} {c}" for a, b, c in faces]
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write("\n".join(lines + rows) + "\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def export_gripper_ply(path: str | os.PathLike, gripper: GripperModel, width: float,
                       T_cam_gripper: np.ndarray) -> Path:
    """The gripper's finger and palm boxes at (T_cam_gripper, width) as a coloured PLY mesh."""
    verts, faces, colors = gripper_mesh(gripper, width, T_cam_gripper)
    return write_ply(path, verts, faces, colors)
