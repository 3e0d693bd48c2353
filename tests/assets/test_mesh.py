"""The OBJ primitives are closed, outward-oriented, convex, of the right size."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from vitacman.assets.mesh import CYLINDER_SEGMENTS, Primitive, mtl_text, obj_text


def pose(rng):
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()
    T[:3, 3] = rng.uniform(-1, 1, 3)
    return T


def signed_volume(vertices, faces):
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    return np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6


PRIMITIVES = [
    (Primitive("box", (0.3, 0.02, 1.1)), 0.3 * 0.02 * 1.1),
    (
        Primitive("cylinder", (0.04, 0.04, 0.5)),
        0.5 * 0.5 * CYLINDER_SEGMENTS * 0.02**2 * np.sin(2 * np.pi / CYLINDER_SEGMENTS),
    ),
]


@pytest.mark.parametrize("primitive, volume", PRIMITIVES, ids=["box", "cylinder"])
def test_closed_outward_and_convex(primitive, volume, rng):
    posed = Primitive(primitive.kind, primitive.size, pose(rng))
    vertices, faces = posed.mesh()
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    directed = {tuple(e) for e in edges.tolist()}
    assert len(directed) == len(edges)  # no directed edge twice: consistent orientation
    assert all((b, a) in directed for a, b in directed)  # every edge has its twin: closed
    assert signed_volume(vertices, faces) == pytest.approx(volume, rel=1e-9)  # > 0: outward
    assert ConvexHull(vertices).volume == pytest.approx(volume, rel=1e-9)  # convex


def test_box_extents_in_its_own_frame():
    vertices, _ = Primitive("box", (0.3, 0.02, 1.1)).local_mesh()
    np.testing.assert_allclose(vertices.max(axis=0) - vertices.min(axis=0), (0.3, 0.02, 1.1))
    np.testing.assert_allclose(vertices.mean(axis=0), 0, atol=1e-15)


def test_obj_text_reads_back(rng):
    primitive = Primitive("cylinder", (0.1, 0.1, 0.2), pose(rng))
    text = obj_text(primitive, "metal", "materials.mtl")
    lines = text.splitlines()
    assert lines[:2] == ["mtllib materials.mtl", "usemtl metal"]
    v = np.array([line.split()[1:] for line in lines if line.startswith("v ")], float)
    f = np.array([line.split()[1:] for line in lines if line.startswith("f ")], int) - 1
    vertices, faces = primitive.mesh()
    np.testing.assert_allclose(v, vertices, atol=5e-7)
    np.testing.assert_array_equal(f, faces)


def test_mtl_and_bad_primitives():
    assert mtl_text({"body": (1.0, 0.5, 0.0)}).startswith("newmtl body\nKd 1 0.5 0\n")
    with pytest.raises(ValueError, match="kind"):
        Primitive("sphere", (1, 1, 1))
    with pytest.raises(ValueError, match="positive"):
        Primitive("box", (1, 0, 1))
