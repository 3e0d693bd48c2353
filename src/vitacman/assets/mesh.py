"""Watertight convex primitives (boxes, cylinders) and their OBJ / MTL text.

A primitive lives in a link frame: `pose` is T_link_primitive (4, 4); a box is centred on its
pose, a cylinder too, with its axis along the pose's z. Meshes are closed, consistently oriented
(counter-clockwise seen from outside, outward normals) and convex, so a simulator's convex hull
of a collision mesh is the mesh itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vitacman.assets.numbers import format_number

CYLINDER_SEGMENTS = 24

# Unit cube corners (index bits: x, y, z) and its 12 outward triangles.
_CUBE = np.array([[(i >> 0) & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], float) - 0.5
_CUBE_FACES = np.array(
    [
        [0, 2, 3],
        [0, 3, 1],  # z-
        [4, 5, 7],
        [4, 7, 6],  # z+
        [0, 1, 5],
        [0, 5, 4],  # y-
        [2, 6, 7],
        [2, 7, 3],  # y+
        [0, 4, 6],
        [0, 6, 2],  # x-
        [1, 3, 7],
        [1, 7, 5],  # x+
    ]
)


@dataclass(frozen=True)
class Primitive:
    """A box (size = full extents (3,)) or a cylinder (size = (2r, 2r, length)), metres."""

    kind: str
    size: tuple[float, float, float]
    pose: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self) -> None:
        if self.kind not in ("box", "cylinder"):
            raise ValueError(f"primitive kind must be box or cylinder, got {self.kind!r}")
        if min(self.size) <= 0:
            raise ValueError(f"primitive sizes must be positive, got {self.size}")

    def local_mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """(vertices (V, 3) in the primitive frame, triangles (F, 3) int)."""
        if self.kind == "box":
            return _CUBE * np.asarray(self.size), _CUBE_FACES
        return _cylinder(self.size[0] / 2, self.size[2])

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """(vertices (V, 3) in the link frame, triangles (F, 3) int)."""
        vertices, faces = self.local_mesh()
        return vertices @ self.pose[:3, :3].T + self.pose[:3, 3], faces


def _cylinder(radius: float, length: float) -> tuple[np.ndarray, np.ndarray]:
    n = CYLINDER_SEGMENTS
    angle = 2 * np.pi * np.arange(n) / n
    ring = np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1)
    bottom = np.column_stack([ring, np.full(n, -length / 2)])
    top = np.column_stack([ring, np.full(n, length / 2)])
    vertices = np.vstack([bottom, top, [[0, 0, -length / 2], [0, 0, length / 2]]])
    i, j = np.arange(n), (np.arange(n) + 1) % n
    c_bottom, c_top = 2 * n, 2 * n + 1
    faces = np.vstack(
        [
            np.column_stack([i, j, n + j]),
            np.column_stack([i, n + j, n + i]),
            np.column_stack([np.full(n, c_bottom), j, i]),
            np.column_stack([np.full(n, c_top), n + i, n + j]),
        ]
    )
    return vertices, faces


def obj_text(primitive: Primitive, material: str, mtllib: str) -> str:
    """OBJ text of one primitive in its link frame, using `material` from `mtllib`."""
    vertices, faces = primitive.mesh()
    lines = [f"mtllib {mtllib}", f"usemtl {material}"]
    lines += ["v " + " ".join(format_number(c) for c in v) for v in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    return "\n".join(lines) + "\n"


def mtl_text(colors: dict[str, tuple[float, float, float]]) -> str:
    """MTL text: one diffuse material per name, colours in [0, 1], in the given order."""
    blocks = [
        f"newmtl {name}\nKd {' '.join(format_number(c, 4) for c in rgb)}\n"
        "Ks 0.05 0.05 0.05\nNs 30\nd 1\n"
        for name, rgb in colors.items()
    ]
    return "\n".join(blocks)
