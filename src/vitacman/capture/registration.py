"""Undistortion, depth-to-colour registration and depth-edge filtering (numpy + OpenCV).

Conventions: OpenCV camera frame, metres, pixel centres at integer (u, v), distortion
coefficients in OpenCV order (k1, k2, p1, p2, k3, k4, k5, k6). Undistorted images keep the
camera matrix K of the distorted one (only the distortion is removed).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from vitacman.capture.images import CaptureError, RawCapture, read_capture
from vitacman.capture.refine import DepthRefiner, NoRefiner, RefinedDepth, make_refiner
from vitacman.geometry import Intrinsics, normals_from_depth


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
    from outside the frame). Pixels where the model cannot be inverted map far outside.
    """
    width, height = _size(intr)
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    pixels = np.stack([u.ravel(), v.ravel()], -1)[:, None, :]
    P = intr.K if K_source is None else np.asarray(K_source, dtype=np.float64)
    dist = np.asarray(distortion, np.float64)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    normalised = cv2.undistortPoints(pixels, intr.K, dist, R=None, P=None, criteria=criteria)
    # the iterative inversion may not converge far out: check by distorting back
    rays = np.concatenate([normalised[:, 0], np.ones((normalised.shape[0], 1))], -1)
    again, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), intr.K, dist)
    bad = np.linalg.norm(again[:, 0] - pixels[:, 0], axis=-1) > 0.01
    x, y = normalised[:, 0, 0], normalised[:, 0, 1]
    mx = np.where(bad, -1e6, P[0, 0] * x + P[0, 2]).reshape(height, width)
    my = np.where(bad, -1e6, P[1, 1] * y + P[1, 2]).reshape(height, width)
    return mx.astype(np.float32), my.astype(np.float32)


def undistort_color(rgb: np.ndarray, intr: Intrinsics, distortion) -> np.ndarray:
    """Undistort a colour image (bilinear); the result has camera matrix intr.K."""
    if not np.any(distortion):
        return np.array(rgb)
    _size(intr, rgb)
    mx, my = undistort_maps(intr, distortion)
    return cv2.remap(rgb, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)


def color_coverage(intr: Intrinsics, distortion) -> np.ndarray:
    """(H, W) bool: the pixels of the undistorted colour image (same K) whose source lies inside
    the raw image, i.e. those that take a colour; the rest is the black border that keeping
    the camera matrix leaves (all True without distortion)."""
    width, height = _size(intr)
    if not np.any(distortion):
        return np.ones((height, width), bool)
    mx, my = undistort_maps(intr, distortion)
    return (mx >= 0) & (mx <= width - 1) & (my >= 0) & (my <= height - 1)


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
                   T_color_depth: np.ndarray, max_footprint: int = 4,
                   footprint_scale: float = 1.2, return_source: bool = False):
    """Undistorted depth (H_d, W_d) in metres -> depth in the (undistorted) colour frame.

    Every valid depth pixel is unprojected, moved to the colour camera by T_color_depth and
    projected with the colour intrinsics. Its footprint (the projection of the depth pixel's
    square grown by `footprint_scale`, so that neighbours at slightly different depths leave no
    cracks; capped at `max_footprint` colour pixels a side) is filled, per colour pixel, with
    the depth at which that pixel's ray meets the point's local surface plane (from the depth
    image's gradient; fronto-parallel at depth edges; clamped to the depth range of one depth
    pixel), so slanted surfaces register without a staircase. Where several land on one colour
    pixel the nearest wins (z-buffer).
    Vectorised: the only Python loop runs over footprint offsets, not pixels.
    Returns (H_c, W_c) float32 metres, 0 where nothing landed; with `return_source` also the
    (H_c, W_c) int64 flat index into the depth image of the depth pixel that won each colour
    pixel (-1 where nothing landed), to carry what was computed on the depth grid along.
    """
    # float32 throughout (python-float constants keep it so): ~1e-4 px, ~0.1 um at 1 m
    depth = np.asarray(depth, dtype=np.float32)
    _size(depth_intr, depth)
    valid = np.isfinite(depth) & (depth > 0)
    vv, uu = np.nonzero(valid)
    vv, uu = vv.astype(np.float32), uu.astype(np.float32)
    empty = np.zeros((color_intr.height, color_intr.width), np.float32)
    nothing = np.full(empty.shape, -1, np.int64)
    if uu.size == 0:
        return (empty, nothing) if return_source else empty
    source = np.flatnonzero(valid.ravel())
    # geometry.unproject_depth's pinhole model, on the valid pixels only (a third of its time)
    z = depth[valid]
    fxd, fyd = float(depth_intr.fx), float(depth_intr.fy)
    cxd, cyd = float(depth_intr.cx), float(depth_intr.cy)
    x = (uu - cxd) / fxd * z
    y = (vv - cyd) / fyd * z
    T = np.asarray(T_color_depth, dtype=np.float64)
    R, t = T[:3, :3].tolist(), T[:3, 3].tolist()
    pc = [R[i][0] * x + R[i][1] * y + R[i][2] * z + t[i] for i in range(3)]
    # local surface plane: tangents dP/du, dP/dv from the depth gradient, normal into colour frame
    gu, gv = _depth_gradient(depth, valid)
    gu, gv = gu[valid], gv[valid]
    xn, yn = (uu - cxd) / fxd, (vv - cyd) / fyd
    tu = (z / fxd + xn * gu, yn * gu, gu)
    tv = (xn * gv, z / fyd + yn * gv, gv)
    nd = (tu[1] * tv[2] - tu[2] * tv[1], tu[2] * tv[0] - tu[0] * tv[2],
          tu[0] * tv[1] - tu[1] * tv[0])
    nrm = [R[i][0] * nd[0] + R[i][1] * nd[1] + R[i][2] * nd[2] for i in range(3)]
    n_dot_p = nrm[0] * pc[0] + nrm[1] * pc[1] + nrm[2] * pc[2]
    z_range = np.abs(gu) + np.abs(gv) + 1e-4  # the plane's z is kept within this of the centre
    # moving half a depth pixel along u (v) moves the point by z / (2 f) along R's column 0 (1)
    half = 0.5 * float(footprint_scale)
    hx, hy = half * z / fxd, half * z / fyd
    fxc, fyc = float(color_intr.fx), float(color_intr.fy)
    cxc, cyc = float(color_intr.cx), float(color_intr.cy)

    def project(sx: float, sy: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q = [pc[i] + sx * hx * R[i][0] + sy * hy * R[i][1] for i in range(3)] if sx or sy else pc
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
    source = source[ok]
    nrm, n_dot_p, z_range = [c[ok] for c in nrm], n_dot_p[ok], z_range[ok]
    lo_u, lo_v = lo_u.astype(np.int64), lo_v.astype(np.int64)
    nu, nv = (hi_u - lo_u).astype(np.int64), (hi_v - lo_v).astype(np.int64)

    W, H = color_intr.width, color_intr.height
    keys, sources = [], []
    for dv in range(int(nv.max(initial=0)) + 1):
        for du in range(int(nu.max(initial=0)) + 1):
            sel = np.flatnonzero((du <= nu) & (dv <= nv)) if du or dv else np.arange(nu.size)
            u, v = lo_u[sel] + du, lo_v[sel] + dv
            inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
            sel, u, v = sel[inside], u[inside], v[inside]
            if sel.size == 0:
                continue
            # the colour ray through (u, v) meets the point's plane at z = (n . p) / (n . r)
            ray_x = (u.astype(np.float32) - cxc) / fxc
            ray_y = (v.astype(np.float32) - cyc) / fyc
            denom = nrm[0][sel] * ray_x + nrm[1][sel] * ray_y + nrm[2][sel]
            z0 = zc[sel]
            with np.errstate(divide="ignore", invalid="ignore"):
                zp = n_dot_p[sel] / denom
            zp = np.where(np.isfinite(zp), np.clip(zp, z0 - z_range[sel], z0 + z_range[sel]), z0)
            z_um = np.clip(np.round(zp * 1e6), 1, 2**32 - 1).astype(np.int64)  # micrometres
            keys.append(((v * W + u) << 32) | z_um)
            sources.append(source[sel])
    if not keys:
        return (empty, nothing) if return_source else empty
    # z-buffer: sort by (pixel, z); the first key of each pixel holds its nearest z
    keys = np.concatenate(keys)
    order = np.argsort(keys, kind="stable")
    keys = keys[order]
    pixel = keys >> 32
    first = np.ones(keys.size, dtype=bool)
    first[1:] = pixel[1:] != pixel[:-1]
    out = np.zeros(H * W)
    out[pixel[first]] = (keys[first] & 0xFFFFFFFF) * 1e-6
    out = out.reshape(H, W).astype(np.float32)
    if not return_source:
        return out
    won = nothing.ravel().copy()
    won[pixel[first]] = np.concatenate(sources)[order][first]
    return out, won.reshape(H, W)


def _depth_gradient(depth: np.ndarray, valid: np.ndarray, edge: float = 0.05
                    ) -> tuple[np.ndarray, np.ndarray]:
    """dz/du, dz/dv per pixel (m per pixel): central differences where both neighbours are valid
    and within `edge` * z, one-sided where only one is, 0 across depth edges."""
    grads = []
    for axis in (1, 0):
        d = np.pad(np.where(valid, depth, np.nan), 1, constant_values=np.nan)
        centre = d[1:-1, 1:-1]
        if axis == 1:
            prev, nxt = d[1:-1, :-2], d[1:-1, 2:]
        else:
            prev, nxt = d[:-2, 1:-1], d[2:, 1:-1]
        with np.errstate(invalid="ignore"):
            fwd, bwd = nxt - centre, centre - prev
            ok_f = np.abs(fwd) <= edge * centre
            ok_b = np.abs(bwd) <= edge * centre
        g = np.where(ok_f & ok_b, 0.5 * (fwd + bwd),
                     np.where(ok_f, fwd, np.where(ok_b, bwd, 0.0)))
        grads.append(np.where(valid, g, 0.0))
    return grads[0], grads[1]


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
    (0 = invalid; the refined depth when a refiner ran), intrinsics of the undistorted colour
    camera, normals (H, W, 3) from that depth in the colour camera frame, facing the camera,
    and their valid mask; sensor_depth: the registered, edge-filtered sensor depth."""

    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: Intrinsics
    normals: np.ndarray
    normals_valid: np.ndarray
    sensor_depth: np.ndarray | None = None
    refinement: RefinedDepth | None = None
    refine_seconds: float = 0.0  # wall time of the depth refiner (the no-op one without)


NORMAL_GRIDS = ("depth", "color")


def smooth_depth(depth: np.ndarray, window: int, edge_threshold: float) -> np.ndarray:
    """The mean of the valid depths in a `window` x `window` box around each valid pixel, over
    those within `edge_threshold` (relative) of its own depth, so that no depth edge is blurred;
    window 1: unchanged."""
    if window <= 1:
        return depth
    d = np.asarray(depth, np.float64)
    valid = d > 0
    total, count = np.zeros_like(d), np.zeros_like(d)
    r = window // 2
    padded = np.pad(d, r)
    H, W = d.shape
    for dv in range(-r, r + 1):
        for du in range(-r, r + 1):
            other = padded[r + dv:r + dv + H, r + du:r + du + W]
            near = (other > 0) & (np.abs(other - d) <= edge_threshold * d)
            total += np.where(near, other, 0.0)
            count += near
    return np.where(valid, total / np.maximum(count, 1), 0.0)


def depth_grid_normals(depth: np.ndarray, cam, source: np.ndarray, edge_threshold: float,
                       window: int = 1, depth_edge_threshold: float | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Normals computed where the depth was measured, carried into the colour image.

    The paper's right/down cross product on the undistorted depth image (depth camera frame),
    rotated into the colour frame and turned to face the colour camera; each colour pixel takes
    the normal of the depth pixel that registration put there (`source`, flat depth-image
    indices, -1 for none). On the colour grid, finer than the depth grid, neighbouring pixels
    share one depth pixel's plane and differences see its millimetre steps: measured in the
    captures page (docs/captures.md). `window` > 1 first averages the depth over that many pixels a
    side (`smooth_depth`): a millimetre step between neighbouring pixels a millimetre apart
    tilts a one-pixel difference by tens of degrees. Returns normals (H_c, W_c, 3) and valid
    (H_c, W_c)."""
    if depth_edge_threshold:  # the colour image's depth-edge filter, where the depth was measured
        depth = filter_depth_edges(depth, depth_edge_threshold)
    smoothed = smooth_depth(depth, window, depth_edge_threshold or edge_threshold)
    normals_d, valid_d = normals_from_depth(smoothed, cam.depth.K, edge_threshold)
    T = np.asarray(cam.T_color_depth, np.float64)
    normals_c = normals_d.reshape(-1, 3) @ T[:3, :3].T
    has = source >= 0
    idx = np.where(has, source, 0)
    normals = normals_c[idx]
    valid = has & valid_d.reshape(-1)[idx]
    # face the colour camera: n . p < 0 for the point p the depth pixel measured
    vv, uu = np.divmod(idx, depth.shape[1])
    z = depth.reshape(-1)[idx].astype(np.float64)
    Kd = cam.depth.K
    p_d = np.stack([(uu - Kd[0, 2]) / Kd[0, 0] * z, (vv - Kd[1, 2]) / Kd[1, 1] * z, z], -1)
    p_c = p_d @ T[:3, :3].T + T[:3, 3]
    flip = (normals * p_c).sum(-1) > 0
    normals[flip] *= -1
    normals[~valid] = 0.0
    return normals, valid


def process_capture(raw: RawCapture, edge_threshold: float | None = 0.03,
                    normal_edge_threshold: float = 0.05, refiner: DepthRefiner | None = None,
                    max_footprint: int = 4, footprint_scale: float = 1.2,
                    normal_grid: str = "depth", normal_window: int = 5) -> RGBDFrame:
    """Undistort both images, register depth into the colour frame (none where the undistorted
    colour image has no colour: `color_coverage`), drop depth edges, refine
    the depth (optional), normals: on the depth grid where the depth was measured, from the
    depth averaged over `normal_window` pixels a side (`normal_grid="depth"`, the default, see
    `depth_grid_normals`), or from the final depth on the colour grid ("color", the paper's
    scheme there); valid only where the final depth is."""
    if normal_grid not in NORMAL_GRIDS:
        raise ValueError(f"capture.normal_grid must be one of {NORMAL_GRIDS}, got {normal_grid!r}")
    cam = raw.camera
    rgb = undistort_color(raw.rgb, cam.color, cam.color_distortion)
    depth = undistort_depth(raw.depth, cam.depth, cam.depth_distortion)
    registered, source = register_depth(depth, cam.depth, cam.color, cam.T_color_depth,
                                        max_footprint=max_footprint,
                                        footprint_scale=footprint_scale, return_source=True)
    # no depth where the undistorted colour image has no colour (its black border)
    registered = np.where(color_coverage(cam.color, cam.color_distortion), registered, 0.0
                          ).astype(np.float32)
    if edge_threshold is not None and edge_threshold > 0:
        registered = filter_depth_edges(registered, edge_threshold)
    if not registered.any():
        raise CaptureError(f"{raw.paths['depth']}: no depth pixel lands in the colour image "
                           f"(check the D2C transform in {raw.paths['camera']})")
    start = time.perf_counter()
    refined = (refiner or NoRefiner())(rgb, registered)
    refine_seconds = time.perf_counter() - start
    if normal_grid == "depth":
        normals, valid = depth_grid_normals(depth, cam, source, normal_edge_threshold,
                                            normal_window, edge_threshold)
        valid &= refined.depth > 0
        normals[~valid] = 0.0
    else:
        normals, valid = normals_from_depth(refined.depth.astype(np.float64), cam.color.K,
                                            normal_edge_threshold)
    return RGBDFrame(rgb, refined.depth, cam.color, normals.astype(np.float32), valid,
                     sensor_depth=registered, refinement=refined, refine_seconds=refine_seconds)


def frame_from_config(cfg) -> RGBDFrame:
    """The `capture` config group (conf/capture/default.yaml) -> the processed frame."""
    r = cfg.get("refiner") or {}  # first: its weights and library are checked before any work
    refiner = make_refiner(cfg.get("depth_refiner", "none"), checkpoint=r.get("checkpoint"),
                           device=r.get("device", "cpu"), model=r.get("model"),
                           iterations=r.get("iterations", 500),
                           threshold=r.get("threshold"), seed=r.get("seed", 0))
    raw = read_capture(cfg["color"], cfg["depth"], cfg["camera"])
    return process_capture(raw, cfg.get("edge_threshold", 0.03),
                           cfg.get("normal_edge_threshold", 0.05), refiner,
                           cfg.get("max_footprint", 4), cfg.get("footprint_scale", 1.2),
                           cfg.get("normal_grid", "depth"), int(cfg.get("normal_window", 5)))
