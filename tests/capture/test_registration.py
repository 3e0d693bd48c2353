"""Undistortion, registration and the depth-edge filter against analytic references."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vitacman.capture import (
    distort_maps,
    filter_depth_edges,
    register_depth,
    undistort_color,
    undistort_depth,
    undistort_maps,
)
from vitacman.geometry import Intrinsics

# a Femto Bolt-like pair: NFOV depth 640x576, colour 1280x720 (scaled down for speed)
DEPTH = Intrinsics(252.1, 252.3, 160.2, 143.6, 320, 288)
COLOR = Intrinsics(373.2, 372.9, 319.6, 183.1, 640, 360)
COLOR_DIST = np.array([0.08, -0.11, 2e-4, -1.5e-4, 0.045, 0.0, 0.0, 0.0])
DEPTH_DIST = np.array([0.3, -0.05, 1e-4, 2e-4, 0.01, 0.32, -0.02, 0.02])  # rational model


def _T_color_depth():
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [0.6, -0.9, 0.3], degrees=True).as_matrix()
    T[:3, 3] = [-0.032, -0.002, 0.004]
    return T


def _rays(intr):
    u, v = np.meshgrid(np.arange(intr.width, dtype=float), np.arange(intr.height, dtype=float))
    return np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], -1)


def plane_depth(intr, n, d):
    """z of the plane n . p = d along each pixel ray (pixel centres at integer u, v)."""
    return d / (_rays(intr) @ n)


@pytest.mark.parametrize("dist,intr", [(COLOR_DIST, COLOR), (DEPTH_DIST, DEPTH)])
def test_distort_then_undistort_points_and_image(dist, intr):
    import cv2

    # points: cv2.projectPoints distorts, the undistortion map takes them back
    rng = np.random.default_rng(0)
    u = rng.uniform(0.1, 0.9, 200) * intr.width
    v = rng.uniform(0.1, 0.9, 200) * intr.height
    rays = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], -1)
    distorted, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), intr.K, dist)
    distorted = distorted[:, 0]
    mx, my = distort_maps(intr, dist)  # at each distorted pixel: its undistorted position
    # the map's values at the distorted points (bilinear) give back (u, v)
    back_u = cv2.remap(mx, distorted[:, 0].astype(np.float32)[None], distorted[:, 1].astype(
        np.float32)[None], cv2.INTER_LINEAR)[0]
    back_v = cv2.remap(my, distorted[:, 0].astype(np.float32)[None], distorted[:, 1].astype(
        np.float32)[None], cv2.INTER_LINEAR)[0]
    assert np.abs(back_u - u).max() < 0.05 and np.abs(back_v - v).max() < 0.05

    # the undistortion map: at undistorted pixel (u, v) it samples where cv2 distorts (u, v) to
    ui, vi = np.round(u).astype(int), np.round(v).astype(int)
    rays_i = np.stack([(ui - intr.cx) / intr.fx, (vi - intr.cy) / intr.fy, np.ones(ui.size)], -1)
    where, _ = cv2.projectPoints(rays_i, np.zeros(3), np.zeros(3), intr.K, dist)
    ux, uy = undistort_maps(intr, dist)
    assert np.abs(ux[vi, ui] - where[:, 0, 0]).max() < 0.01
    assert np.abs(uy[vi, ui] - where[:, 0, 1]).max() < 0.01

    # image: a smooth analytic pattern, distorted through the model, undistorted back
    uu, vv = np.meshgrid(np.arange(intr.width, dtype=float), np.arange(intr.height, dtype=float))

    def pattern(x, y):
        return 127.5 + 100 * np.sin(x / 9.0) * np.cos(y / 11.0)

    img = pattern(mx, my).astype(np.float32)  # distorted image of the pattern
    rgb = np.repeat(img[..., None], 3, -1)
    und = undistort_color(rgb, intr, dist)
    inner = (slice(intr.height // 8, -intr.height // 8), slice(intr.width // 8, -intr.width // 8))
    err = np.abs(und[..., 0] - pattern(uu, vv))[inner]
    assert np.median(err) < 0.5 and err.max() < 3.0  # grey levels; slope up to ~11 per pixel


def test_depth_undistortion_never_mixes_depths():
    d = np.full((DEPTH.height, DEPTH.width), 2.0, np.float32)
    d[:, DEPTH.width // 2:] = 1.0
    d[:5] = 0.0
    out = undistort_depth(d, DEPTH, DEPTH_DIST)
    assert set(np.unique(out)) <= {0.0, 1.0, 2.0}


def test_registration_matches_analytic_plane_and_box():
    T = _T_color_depth()
    R, t = T[:3, :3], T[:3, 3]
    n = np.array([0.25, -0.3, -1.0])
    n /= np.linalg.norm(n)
    d = -1.3
    depth = plane_depth(DEPTH, n, d)
    nc, dc = R @ n, d + (R @ n) @ t  # the same plane in the colour frame
    truth = plane_depth(COLOR, nc, dc)
    reg = register_depth(depth, DEPTH, COLOR, T)
    # every colour pixel whose ray meets the plane inside the depth image is filled
    pts_c = _rays(COLOR) * truth[..., None]
    pts_d = (pts_c - t) @ R
    ud = DEPTH.fx * pts_d[..., 0] / pts_d[..., 2] + DEPTH.cx
    vd = DEPTH.fy * pts_d[..., 1] / pts_d[..., 2] + DEPTH.cy
    seen = (ud > 1) & (ud < DEPTH.width - 2) & (vd > 1) & (vd < DEPTH.height - 2)
    assert seen.mean() > 0.4
    assert (reg[seen] > 0).all()  # no holes inside the footprint
    assert not (reg[~seen & ((ud < -2) | (ud > DEPTH.width + 1))] > 0).any()
    err = np.abs(reg - truth)[reg > 0]
    assert np.median(err) < 0.5e-3 and np.percentile(err, 99) < 1.0e-3 and err.max() < 2e-3

    # a box in front of the plane: the z-buffer keeps the nearer surface
    box = depth.copy()
    rays_d = _rays(DEPTH)
    box_z = 0.9
    inside = (np.abs(rays_d[..., 0] * box_z) < 0.15) & (np.abs(rays_d[..., 1] * box_z) < 0.1)
    box[inside] = box_z
    reg_box = register_depth(box, DEPTH, COLOR, T)
    # analytic: the box face (z = 0.9 in the depth frame) seen from the colour camera
    ray_c = _rays(COLOR)
    o_d = -R.T @ t  # colour centre in the depth frame
    dir_d = ray_c @ R  # colour rays in the depth frame
    s = (box_z - o_d[2]) / dir_d[..., 2]
    hit = o_d + s[..., None] * dir_d
    on_face = (np.abs(hit[..., 0]) < 0.145) & (np.abs(hit[..., 1]) < 0.095)
    face_z = (s[..., None] * ray_c)[..., 2]
    face_err = np.abs(reg_box - face_z)[on_face]
    assert np.percentile(face_err, 99) < 1e-3


def test_depth_edge_filter_step():
    d = np.full((20, 30), 1.0, np.float32)
    d[:, 15:] = 1.5
    out = filter_depth_edges(d, threshold=0.03)
    assert (out[:, 14:16] == 0).all()  # both sides of the step, within the 3x3 window
    assert (out[:, :14] == 1.0).all() and (out[:, 16:] == 1.5).all()
    # a smooth slope under the threshold is kept; invalid pixels stay invalid, not edges
    ramp = np.tile(np.linspace(1.0, 1.2, 30, dtype=np.float32), (20, 1))
    ramp[5, 5] = 0.0
    out = filter_depth_edges(ramp, threshold=0.03)
    assert out[5, 5] == 0 and (out > 0).sum() == ramp.size - 1
