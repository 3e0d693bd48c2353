"""Undistortion, depth-to-colour registration and depth-edge filtering (numpy + OpenCV).

Conventions: OpenCV camera frame, metres, pixel centres at integer (u, v), distortion
coefficients in OpenCV order (k1, k2, p1, p2, k3, k4, k5, k6). Undistorted images keep the
camera matrix K of the distorted one (only the distortion is removed).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from vitacman.capture.images import CaptureError, RawCapture
from vitacman.geometry import Intrinsics, normals_from_depth


def _K(intr) -> np.ndarray:
    return intr.K if isinstance(intr, Intrinsics) else np.asarray(intr, dtype=np.float64)


def _size(intr: Intrinsics, image: np.ndarray | None = None) -> tuple[int, int]:
    if image is not None and image.shape[:2] != (intr.height, intr.width):
        raise ValueError(f"image is {image.shape[1]}x{image.shape[0]}, the intrinsics say "
                         f"{intr.width}x{intr.height}")
    return intr.width, intr.height


def undistort_maps(intr: Intrinsics, distortion) -> tuple[np.ndarray, np.ndarray]:
    """For each pixel of the undistorted image (same K), where to sample the distorted one."""
    width, height = _size(intr)
    return cv2.initUndistortRectifyMap(intr.K, np.asarray(distortion, np.float64), None, intr.K,
                                       (width, height), cv2.CV_32FC1)


def distort_maps(intr: Intrinsics, distortion, K_source=None) -> tuple[np.ndarray, np.ndarray]:
    """For each pixel of the distorted image, where to sample an undistorted pinhole image.

    `K_source` is the camera matrix of the undistorted image to sample (default: `intr.K`;
    a larger canvas with the same focal length covers the pixels that distortion pulls in
    from outside the frame).
    """
    width, height = _size(intr)
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    pixels = np.stack([u.ravel(), v.ravel()], -1)[:, None, :]
    P = intr.K if K_source is None else np.asarray(K_source, dtype=np.float64)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)
    undistorted = cv2.undistortPointsIter(pixels, intr.K, np.asarray(distortion, np.float64),
                                          None, P, criteria).reshape(height, width, 2)
    return undistorted[..., 0].astype(np.float32), undistorted[..., 1].astype(np.float32)


def undistort_color(rgb: np.ndarray, intr: Intrinsics, distortion) -> np.ndarray:
    """Undistort a colour image (bilinear); the result has camera matrix intr.K."""
    if not np.any(distortion):
        return np.array(rgb)
    _size(intr, rgb)
    mx, my = undistort_maps(intr, distortion)
    return cv2.remap(rgb, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)


def undistort_depth(depth: np.ndarray, intr: Intrinsics, distortion) -> np.ndarray:
    """Undistort a depth image with nearest-neighbour sampling (never mixes depths across an
    edge); pixels that fall outside the sensor get 0 (invalid)."""
    if not np.any(distortion):
        return np.array(depth)
    _size(intr, depth)
    mx, my = undistort_maps(intr, distortion)
    return cv2.remap(np.ascontiguousarray(depth, dtype=np.float32), mx, my, cv2.INTER_NEAREST,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def register_depth(depth: np.ndarray, depth_intr: Intrinsics, color_intr: Intrinsics,
                   T_color_depth: np.ndarray, max_footprint: int = 4) -> np.ndarray:
    """Undistorted depth (H_d, W_d) in metres -> depth in the (undistorted) colour frame.

    Every valid depth pixel is unprojected, moved to the colour camera by T_color_depth and
    projected with the colour intrinsics. Its footprint (the projection of the depth pixel's
    square, capped at `max_footprint` colour pixels a side) is filled with the point's
    colour-frame z; where several land on one colour pixel the nearest wins (z-buffer).
    Vectorised: the only Python loop runs over footprint offsets, not pixels.
    Returns (H_c, W_c) float32 metres, 0 where nothing landed.
    """
    depth = np.asarray(depth, dtype=np.float64)
    _size(depth_intr, depth)
    valid = np.isfinite(depth) & (depth > 0)
    vv, uu = np.nonzero(valid)
    if uu.size == 0:
        return np.zeros((color_intr.height, color_intr.width), np.float32)
    # geometry.unproject_depth's pinhole model, on the valid pixels only (a third of its time)
    z = depth[vv, uu]
    x = (uu - depth_intr.cx) / depth_intr.fx * z
    y = (vv - depth_intr.cy) / depth_intr.fy * z
    T = np.asarray(T_color_depth, dtype=np.float64)
    R, t = T[:3, :3], T[:3, 3]
    pc = [R[i, 0] * x + R[i, 1] * y + R[i, 2] * z + t[i] for i in range(3)]
    # moving half a depth pixel along u (v) moves the point by z / (2 f) along R's column 0 (1)
    hx, hy = 0.5 * z / depth_intr.fx, 0.5 * z / depth_intr.fy
    fxc, fyc, cxc, cyc = color_intr.fx, color_intr.fy, color_intr.cx, color_intr.cy

    def project(sx: float, sy: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q = [pc[i] + sx * hx * R[i, 0] + sy * hy * R[i, 1] for i in range(3)] if sx or sy else pc
        with np.errstate(divide="ignore", invalid="ignore"):
            return fxc * q[0] / q[2] + cxc, fyc * q[1] / q[2] + cyc, q[2]

    uc, vc, zc = project(0.0, 0.0)
    ua, va, _ = project(-1.0, -1.0)
    ub, vb, _ = project(1.0, 1.0)
    ok = (zc > 0) & np.isfinite(uc) & np.isfinite(vc)
    # colour pixel centres inside the footprint; at least the one nearest the centre
    centre_u, centre_v = np.floor(uc + 0.5), np.floor(vc + 0.5)
    lo_u = np.ceil(np.minimum(ua, ub) - 1e-9)
    hi_u = np.ceil(np.maximum(ua, ub) - 1e-9) - 1
    lo_v = np.ceil(np.minimum(va, vb) - 1e-9)
    hi_v = np.ceil(np.maximum(va, vb) - 1e-9) - 1
    empty_u, empty_v = hi_u < lo_u, hi_v < lo_v
    lo_u, hi_u = np.where(empty_u, centre_u, lo_u), np.where(empty_u, centre_u, hi_u)
    lo_v, hi_v = np.where(empty_v, centre_v, lo_v), np.where(empty_v, centre_v, hi_v)
    k = int(max_footprint)
    hi_u, hi_v = np.minimum(hi_u, lo_u + k - 1), np.minimum(hi_v, lo_v + k - 1)
    ok &= np.isfinite(lo_u) & np.isfinite(lo_v) & (hi_u >= 0) & (hi_v >= 0)
    ok &= (lo_u < color_intr.width) & (lo_v < color_intr.height)
    lo_u, hi_u, lo_v, hi_v, zc = lo_u[ok], hi_u[ok], lo_v[ok], hi_v[ok], zc[ok]
    lo_u, lo_v = lo_u.astype(np.int64), lo_v.astype(np.int64)
    nu, nv = (hi_u - lo_u).astype(np.int64), (hi_v - lo_v).astype(np.int64)

    W, H = color_intr.width, color_intr.height
    z_um = np.minimum(np.round(zc * 1e6), 2**32 - 1).astype(np.int64)  # z in micrometres
    keys = []
    for dv in range(k):
        for du in range(k):
            sel = (du <= nu) & (dv <= nv)
            if not sel.any():
                continue
            u, v = lo_u[sel] + du, lo_v[sel] + dv
            inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
            keys.append(((v[inside] * W + u[inside]) << 32) | z_um[sel][inside])
    # z-buffer: sort by (pixel, z); the first key of each pixel holds its nearest z
    keys = np.sort(np.concatenate(keys))
    pixel = keys >> 32
    first = np.ones(keys.size, dtype=bool)
    first[1:] = pixel[1:] != pixel[:-1]
    out = np.zeros(H * W)
    out[pixel[first]] = (keys[first] & 0xFFFFFFFF) * 1e-6
    return out.reshape(H, W).astype(np.float32)


def filter_depth_edges(depth: np.ndarray, threshold: float = 0.03) -> np.ndarray:
    """Invalidate (set 0) pixels whose 3x3 window spans a relative depth range
    (max - min) / depth above `threshold`. Invalid (0) neighbours are ignored; a pixel is
    judged on the valid pixels of its window."""
    depth = np.asarray(depth, dtype=np.float32)
    valid = np.isfinite(depth) & (depth > 0)
    hi = ndimage.maximum_filter(np.where(valid, depth, -np.inf), size=3, mode="nearest")
    lo = ndimage.minimum_filter(np.where(valid, depth, np.inf), size=3, mode="nearest")
    with np.errstate(invalid="ignore", divide="ignore"):
        edge = (hi - lo) > threshold * depth
    return np.where(valid & ~edge, depth, 0.0).astype(np.float32)


# --- a whole capture ---------------------------------------------------------------------------
@dataclass
class RGBDFrame:
    """Undistorted, colour-frame RGB-D: rgb (H, W, 3) uint8, depth (H, W) float32 metres
    (0 = invalid), intrinsics of the undistorted colour camera, normals (H, W, 3) in the colour
    camera frame facing the camera and their valid mask."""

    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: Intrinsics
    normals: np.ndarray
    normals_valid: np.ndarray


def process_capture(raw: RawCapture, edge_threshold: float | None = 0.03,
                    normal_edge_threshold: float = 0.05) -> RGBDFrame:
    """Undistort both images, register depth into the colour frame, drop depth edges, normals."""
    cam = raw.camera
    rgb = undistort_color(raw.rgb, cam.color, cam.color_distortion)
    depth = undistort_depth(raw.depth, cam.depth, cam.depth_distortion)
    registered = register_depth(depth, cam.depth, cam.color, cam.T_color_depth)
    if edge_threshold is not None and edge_threshold > 0:
        registered = filter_depth_edges(registered, edge_threshold)
    if not registered.any():
        raise CaptureError(f"{raw.paths['depth']}: no depth pixel lands in the colour image "
                           f"(check the D2C transform in {raw.paths['camera']})")
    normals, valid = normals_from_depth(registered.astype(np.float64), cam.color.K,
                                        normal_edge_threshold)
    return RGBDFrame(rgb, registered, cam.color, normals.astype(np.float32), valid)
