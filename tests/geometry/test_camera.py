import numpy as np
import pytest

from vitacman.geometry import (
    Intrinsics,
    normals_from_depth,
    normals_from_points,
    project_points,
    unproject_depth,
)

CAM = Intrinsics.from_fov(np.deg2rad(60), 320, 240)


def rays(cam: Intrinsics = CAM) -> np.ndarray:
    """Unit-depth ray directions (H, W, 3) through every pixel centre."""
    v, u = np.mgrid[0 : cam.height, 0 : cam.width].astype(float)
    return np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones_like(u)], -1)


def angle_deg(a, b):
    return np.degrees(np.arccos(np.clip((a * b).sum(-1), -1, 1)))


def test_unproject_then_project_roundtrip(rng):
    depth = rng.uniform(0.5, 3.0, size=(CAM.height, CAM.width))
    depth[10, 20] = 0.0
    depth[11, 20] = np.nan
    points, valid = unproject_depth(depth, CAM)
    assert not valid[10, 20] and not valid[11, 20] and valid.sum() == depth.size - 2
    np.testing.assert_allclose(points[..., 2][valid], depth[valid])
    uv = project_points(points[valid], CAM.K)
    v, u = np.nonzero(valid)
    np.testing.assert_allclose(uv, np.c_[u, v], atol=1e-9)
    assert np.all(points[~valid] == 0)


def test_plane_normals_match_the_analytic_normal():
    n_true = np.array([0.3, -0.2, -1.0])
    n_true /= np.linalg.norm(n_true)  # faces the camera (n . p < 0 for p on the plane)
    offset = -1.5  # plane n . p = offset
    d = rays()
    depth = offset / (d @ n_true)  # ray-plane intersection: z = offset / (n . ray)
    normals, valid = normals_from_depth(depth, CAM)
    assert valid[:-1, :-1].all() and not valid[-1].any() and not valid[:, -1].any()
    assert angle_deg(normals[valid], n_true).max() < 1e-5  # arccos resolution


def sphere_normal_errors(cam: Intrinsics) -> np.ndarray:
    """Angle errors (deg) of depth normals against the analytic normals of a sphere."""
    centre, radius = np.array([0.05, -0.02, 1.2]), 0.35
    d = rays(cam)
    # |z d - c|^2 = r^2  ->  z^2 |d|^2 - 2 z d.c + |c|^2 - r^2 = 0, nearest root
    a, b, c = (d * d).sum(-1), -2 * d @ centre, centre @ centre - radius**2
    disc = b * b - 4 * a * c
    depth = np.where(disc > 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), 0.0)
    normals, valid = normals_from_depth(depth, cam, edge_threshold=0.05)
    points, _ = unproject_depth(depth, cam)
    assert ((normals[valid] * points[valid]).sum(-1) < 0).all()  # all face the camera
    n_true = (points - centre) / radius
    view = -points / np.maximum(np.linalg.norm(points, axis=-1, keepdims=True), 1e-12)
    inner = valid & ((n_true * view).sum(-1) > 0.3)  # away from the grazing silhouette
    assert inner.sum() > 0.5 * (depth > 0).sum()
    return angle_deg(normals[inner], n_true[inner])


def test_sphere_normals_match_the_analytic_normal_to_first_order():
    # The right/down cross product is the normal half a pixel away: its error is about the
    # angle a pixel subtends on the sphere (z / (f r) rad), and halves when pixels halve.
    coarse = sphere_normal_errors(CAM)
    fine = sphere_normal_errors(Intrinsics.from_fov(np.deg2rad(60), 640, 480))
    pixel_angle = np.degrees(1.2 / (CAM.fx * 0.35))
    # (the footprint stretches by up to 1 / 0.3 towards the silhouette)
    assert np.median(coarse) < 0.8 * pixel_angle and coarse.max() < 4.0 * pixel_angle
    assert 1.7 < np.median(coarse) / np.median(fine) < 2.3


def test_depth_edges_and_holes_are_invalid():
    depth = np.full((CAM.height, CAM.width), 2.0)
    depth[:, 160:] = 1.0  # a step: foreground on the right
    depth[100, 50] = 0.0  # a hole
    normals, valid = normals_from_depth(depth, CAM, edge_threshold=0.05)
    assert not valid[:, 159].any()  # right neighbour across the step
    assert not valid[100, 50] and not valid[100, 49] and not valid[99, 50]
    assert valid[:, 10].sum() == CAM.height - 1  # all but the last row
    np.testing.assert_allclose(normals[valid], np.broadcast_to([0, 0, -1.0], normals[valid].shape),
                               atol=1e-12)


def test_bad_shapes_and_intrinsics():
    with pytest.raises(ValueError, match="H, W"):
        unproject_depth(np.ones((2, 3, 4)), CAM)
    with pytest.raises(ValueError, match="positive"):
        Intrinsics(0.0, 1.0, 0.0, 0.0, 10, 10)
    with pytest.raises(ValueError, match="H, W, 3"):
        normals_from_points(np.ones((4, 4, 3)), np.ones((4, 5), bool))
    K = Intrinsics.from_matrix(CAM.K, CAM.width, CAM.height)
    assert K == CAM
