"""Grasp selection on the holdable region: a collision-free parallel-jaw grasp (paper, "Grasp
Selection"): grasp point g = the holdable centroid, rotations about the approach axis sampled,
the collision-free one with minimal opening kept, ties broken towards the robot's home pose
using the gripper's two-fold symmetry.

Everything is in the camera frame (OpenCV: x right, y down, z forward), metres, radians. The
gripper frame is documented in `vitacman.perception.gripper`: z = approach (into the surface),
y = closing axis, origin midway between the fingertips. The result's pose is `T_cam_gripper`.

Algorithm (`select_grasp`):
1. g0 = centroid of the holdable points. The normals of the movable part's surface (movable
   and not holdable) within `normal_radius` of g0 (the `min_surface_normals` nearest if
   fewer) are split into modes (mean shift on S^2 with Fréchet means, most supported first,
   up to `max_approaches`); each mode, negated (pointing into the surface), is an approach
   axis a, tried in turn until one admits a grasp (a handle stands off one face of a door but
   may be flush with its edge face, which a view can show larger).
2. g = the holdable centroid weighted by how much each point faces the gripper, max(0, -n.a)
   (`weight_by_facing`), else g0; then (`snap_to_handle`) moved along a to the front-most
   holdable point on its line, so that g lies on the handle's front even where the centroid
   falls in the air (a bar on posts), without moving it across the handle.
3. Rotations theta_k = k * rotation_step in [0, pi) about a (the pose at theta + pi is the same
   grasp); insertion depths d (fingertips at g + d a) from `approach_depth` down to `min_depth`.
   For every (rotation, depth) at once, every cloud point near g is expressed in the gripper
   frame; collision = any point inside a finger box or the palm box grown by the margin
   (`margin` + `spacing_margin` x the handle's point spacing).
4. A width is clear when no point is inside a finger box, no non-handle point lies between
   the fingers (closing would grasp it), the palm is clear and at least `min_enclosed_points`
   handle points are held: between the fingers and at least `contact_depth` behind the
   fingertips (not in the margin beyond them), so that the pads overlap the handle
   (fingertips stopped at the handle's front face would close on air).
   The approach state at each (rotation, depth) is the widest opening (up to `max_opening`)
   that keeps every non-handle point outside the gripper; per rotation the depth is the
   deepest one whose approach state is clear (the insertion backed off until the fingers
   clear the surface, and the fingertips stay a margin short of the plane of the approach
   face, seen or hidden under the handle), and the width the smallest clear opening found
   below it by bisection (to `width_resolution`), checked once more at the returned value.
5. Among feasible rotations: widths within `width_tolerance` of the smallest, then the
   geodesic distance of the pose (or of its pi-flipped twin) to `home_orientation`.
A grasp that collides is never returned: no feasible rotation gives `valid=False` and a reason
(where a surface blocks the fingers at every rotation: the best room beside the grasp point
against the finger's need, and where that surface lies, e.g. an overhang in front of the handle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from vitacman.geometry import (
    axis_angle_to_matrix,
    frechet_mean_s2,
    knn_indices,
    make_transform,
    normalize,
)
from vitacman.perception.gripper import GripperModel

SPACING_NEIGHBOUR = 1  # point spacing = median distance to this nearest neighbour


@dataclass(frozen=True)
class GraspSettings:
    """Search parameters (metres, degrees for the rotation step).

    approach_depth: nominal insertion of the fingertips past g along the approach;
    min_depth: the shallowest insertion tried when backing off; depth_step: the back-off step;
    rotation_step_deg: sampling step of rotations about the approach axis (over 180 degrees);
    margin: clearance added around every gripper box in the collision test;
    spacing_margin: plus this many times the handle's point spacing (median distance of a
    holdable point to its nearest neighbour): a sparse cloud can put the true surface a
    spacing or more beyond the outermost sample (pixels at depth edges lose their normals and
    are dropped);
    width_tolerance: widths this close to the smallest count as minimal (home pose decides);
    width_resolution: bisection stops when the bracket is this narrow;
    normal_radius: surface normals within this distance of the holdable centroid give the
    approach; min_surface_normals: fewer than this there -> the nearest this many;
    min_enclosed_points: handle points that must lie between the fingers (held);
    contact_depth: a handle point between the fingers is held only this far or more behind
    the fingertips: the pads must overlap the handle along the approach, not stop at (or a
    margin short of) its front face (the sensor's pads start 1 mm behind the fingertips);
    weight_by_facing: weight the holdable centroid by max(0, -n . approach);
    snap_to_handle: move g along the approach to the front-most holdable point on its line
    (laterally within 1.5 point spacings of it, or the nearest): a centroid can lie in the
    air (between a bar's posts, inside a U-shaped pull) or inside the handle;
    mode_window_deg: half-angle of the mean-shift window for the surface's normal modes;
    max_approaches: that many modes (most supported first) are tried as approach axes;
    min_mode_fraction / min_mode_normals: a mode needs this fraction of the surface normals
    and this many of them.
    """

    approach_depth: float = 0.02
    min_depth: float = 0.0
    depth_step: float = 0.002
    rotation_step_deg: float = 5.0
    margin: float = 0.003
    spacing_margin: float = 1.0
    width_tolerance: float = 0.002
    width_resolution: float = 1e-4
    normal_radius: float = 0.06
    min_surface_normals: int = 10
    min_enclosed_points: int = 3
    contact_depth: float = 0.001
    weight_by_facing: bool = True
    snap_to_handle: bool = True
    mode_window_deg: float = 20.0
    max_approaches: int = 3
    min_mode_fraction: float = 0.01
    min_mode_normals: int = 5

    def __post_init__(self) -> None:
        positive = ("depth_step", "rotation_step_deg", "width_resolution", "normal_radius")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"GraspSettings.{name} must be > 0, got {getattr(self, name)}")
        for name in ("margin", "width_tolerance", "spacing_margin", "contact_depth"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"GraspSettings.{name} must be >= 0, got {getattr(self, name)}")
        if self.min_depth > self.approach_depth:
            raise ValueError(f"GraspSettings.min_depth ({self.min_depth}) > approach_depth "
                             f"({self.approach_depth})")
        if self.rotation_step_deg > 180:
            raise ValueError("GraspSettings.rotation_step_deg must be <= 180")
        if not 0 < self.mode_window_deg < 90 or self.max_approaches < 1 \
                or not 0 < self.min_mode_fraction <= 1:
            raise ValueError("GraspSettings: mode_window_deg in (0, 90), max_approaches >= 1, "
                             "min_mode_fraction in (0, 1] required")
        if self.min_surface_normals < 1 or self.min_enclosed_points < 1 \
                or self.min_mode_normals < 1:
            raise ValueError("GraspSettings.min_surface_normals, min_enclosed_points and "
                             "min_mode_normals must be >= 1")


@dataclass
class GraspResult:
    """The selected grasp (camera frame) or why there is none.

    valid: a collision-free grasp was found; reason: "" when valid, else why not.
    T_cam_gripper (4, 4): gripper pose (None when invalid); width: finger opening (m);
    depth: insertion of the fingertips past g along the approach (m), so the pose's origin is
    grasp_point + depth * approach; grasp_point g (3,) and approach (3,) (None when they could
    not be computed); angle: rotation about the approach of the chosen pose (rad, [0, 2 pi));
    home_distance: its geodesic distance to the home orientation (rad); margin: the collision
    clearance used (m), `margin` plus `spacing_margin` times the handle's point spacing.
    angles / widths / depths (K,): every sampled rotation in [0, pi), NaN where infeasible.
    """

    valid: bool
    reason: str
    T_cam_gripper: np.ndarray | None = None
    width: float = math.nan
    depth: float = math.nan
    grasp_point: np.ndarray | None = None
    approach: np.ndarray | None = None
    angle: float = math.nan
    home_distance: float = math.nan
    margin: float = math.nan
    angles: np.ndarray = field(default_factory=lambda: np.zeros(0))
    widths: np.ndarray = field(default_factory=lambda: np.zeros(0))
    depths: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def n_feasible(self) -> int:
        return int(np.isfinite(self.widths).sum())

    def as_dict(self) -> dict:
        """JSON-ready: arrays as lists, NaN as None."""
        def plain(v):
            if isinstance(v, np.ndarray):
                return [plain(x) for x in v.tolist()] if v.ndim else plain(v.item())
            if isinstance(v, list):
                return [plain(x) for x in v]
            if isinstance(v, float) and not math.isfinite(v):
                return None
            return v

        return {f.name: plain(getattr(self, f.name)) for f in fields(self)}


# --------------------------------------------------------------------------------- config

def load_gripper_config(cfg: Any) -> tuple[GripperModel, GraspSettings, np.ndarray]:
    """(gripper, settings, home_orientation (3, 3)) from a mapping such as the `gripper`
    config group (conf/gripper/default.yaml); unknown keys are an error."""
    if hasattr(cfg, "items") and not isinstance(cfg, dict):
        from omegaconf import OmegaConf

        cfg = OmegaConf.to_container(cfg, resolve=True)
    cfg = dict(cfg)
    g_keys = {f.name for f in fields(GripperModel)}
    s_keys = {f.name for f in fields(GraspSettings)}
    unknown = set(cfg) - g_keys - s_keys - {"home_orientation"}
    if unknown:
        raise ValueError(f"unknown gripper config keys: {sorted(unknown)}")
    gripper = GripperModel(**{k: v for k, v in cfg.items() if k in g_keys})
    settings = GraspSettings(**{k: v for k, v in cfg.items() if k in s_keys})
    home = check_rotation(np.asarray(cfg.get("home_orientation", np.eye(3)), dtype=np.float64),
                          "home_orientation")
    return gripper, settings, home


def check_rotation(R: np.ndarray, name: str = "rotation") -> np.ndarray:
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (3, 3) or not np.isfinite(R).all():
        raise ValueError(f"{name} must be a finite (3, 3) rotation matrix, got shape {R.shape}")
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-4 or np.linalg.det(R) <= 0:
        raise ValueError(f"{name} is not a rotation matrix (orthonormal, det +1)")
    return R


# --------------------------------------------------------------------------------- helpers

def _mask(mask, n: int, name: str) -> np.ndarray:
    mask = np.asarray(mask)
    if mask.dtype != bool:
        raise ValueError(f"{name} must be a boolean mask, got dtype {mask.dtype} (compare part "
                         "ids with the part, e.g. sample['movable'] == k)")
    if mask.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {mask.shape}")
    return mask


def rotation_distance(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Geodesic angle (rad) between rotations (..., 3, 3), broadcast."""
    cos = (np.trace(np.swapaxes(R_a, -1, -2) @ R_b, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def approach_frames(approach: np.ndarray, home: np.ndarray,
                    angles: np.ndarray) -> np.ndarray:
    """(K, 3, 3) gripper orientations with z = approach, rotated by `angles` about it from the
    frame whose closing axis y is the home closing axis projected perpendicular to approach."""
    ref = home[:, 1] - approach * (home[:, 1] @ approach)
    if np.linalg.norm(ref) < 1e-6:  # home's closing axis along the approach: use its x axis
        ref = home[:, 0] - approach * (home[:, 0] @ approach)
    y0 = ref / np.linalg.norm(ref)
    R0 = np.c_[np.cross(y0, approach), y0, approach]
    Rz = axis_angle_to_matrix(np.broadcast_to(approach, (len(angles), 3)).copy(), angles)
    return Rz @ R0


def _invalid(reason: str, **kw) -> GraspResult:
    return GraspResult(valid=False, reason=reason, **kw)


# ------------------------------------------------------------------------------ selection

def select_grasp(points_cam, normals_cam, movable_mask, holdable_mask,
                 gripper: GripperModel | None = None, home_orientation=None,
                 settings: GraspSettings | None = None) -> GraspResult:
    """A collision-free parallel-jaw grasp on the holdable region of one movable part.

    points_cam (N, 3), normals_cam (N, 3) camera frame (normals facing the camera; zero or
    non-finite normals are ignored), movable_mask (N,) bool: the part, holdable_mask (N,) bool:
    its handle (normally a subset of the part). Collisions are tested against the whole cloud;
    points with non-finite coordinates are ignored. home_orientation (3, 3): the gripper's
    home orientation in camera frame (default identity). Malformed input raises ValueError;
    an input with no feasible grasp returns `valid=False` with a reason.
    """
    gripper = gripper or GripperModel()
    settings = settings or GraspSettings()
    home = check_rotation(np.eye(3) if home_orientation is None else home_orientation,
                          "home_orientation")
    points = np.asarray(points_cam, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points_cam must be (N, 3), got {points.shape}")
    if normals_cam is None:
        raise ValueError("normals_cam is required (the approach comes from surface normals)")
    normals = np.asarray(normals_cam, dtype=np.float64)
    if normals.shape != points.shape:
        raise ValueError(f"normals_cam must be {points.shape}, got {normals.shape}")
    n = len(points)
    movable = _mask(movable_mask, n, "movable_mask")
    holdable = _mask(holdable_mask, n, "holdable_mask")

    finite = np.isfinite(points).all(1)
    hold = holdable & finite
    if not hold.any():
        return _invalid("empty holdable mask: no handle points")
    g0 = points[hold].mean(0)

    # approach: into the movable surface around the handle
    used = np.flatnonzero((movable | holdable) & finite)  # only these normals are needed
    unit, normal_ok = np.zeros_like(normals), np.zeros(n, dtype=bool)
    nu = np.where(np.isfinite(normals[used]), normals[used], 0.0)
    unit[used], normal_ok[used] = normalize(nu)
    surface = np.flatnonzero(movable & ~holdable & finite & normal_ok)
    if len(surface) == 0:
        return _invalid("no valid normals on the movable surface around the handle",
                        grasp_point=g0)
    dist = np.linalg.norm(points[surface] - g0, axis=1)
    near = surface[dist <= settings.normal_radius]
    if len(near) < settings.min_surface_normals:
        k = min(settings.min_surface_normals, len(surface))
        near = surface[knn_indices(points[surface], k, g0[None])[0]]
    modes = normal_modes(unit[near], settings.mode_window_deg, settings.max_approaches,
                         settings.min_mode_fraction, settings.min_mode_normals)
    if not modes:
        return _invalid(f"the {len(near)} movable-surface normals around the handle have no "
                        f"dominant direction (a mode needs {settings.min_mode_normals} of them "
                        f"within {settings.mode_window_deg:g} deg)", grasp_point=g0)
    # each dominant normal direction of the surface (by support) is an approach candidate:
    # the first that admits a collision-free grasp wins (the handle stands off that face)
    tried = []
    for normal in modes:
        face = near[unit[near] @ normal >= math.cos(math.radians(settings.mode_window_deg))]
        result = _grasp_along(-normal, points, finite, holdable, unit, normal_ok, g0, gripper,
                              home, settings, points[face])
        if result.valid:
            return result
        tried.append(result)
    if len(tried) > 1:  # the main approach's result, with every approach's reason
        tried[0].reason = f"none of {len(tried)} approach axes admits a grasp: " + "; ".join(
            f"[{i + 1}] {r.reason}" for i, r in enumerate(tried))
    return tried[0]


def normal_modes(unit_normals: np.ndarray, window_deg: float, max_modes: int,
                 min_fraction: float, min_count: int = 1) -> list[np.ndarray]:
    """Dominant directions of unit normals (N, 3), most supported first: from the densest
    normal, the Fréchet mean of the normals within `window_deg` of the estimate, iterated to a
    fixed point (mean shift on S^2); its normals are then removed and the next mode sought.
    A mode needs at least `min_fraction` of the normals and `min_count` of them."""
    cos_w = math.cos(math.radians(window_deg))
    rest = np.asarray(unit_normals, dtype=np.float64)
    total = len(rest)
    modes: list[np.ndarray] = []
    need = max(1, min_count, min_fraction * total)
    while len(modes) < max_modes and len(rest) >= need:
        sub = rest[:: max(1, len(rest) // 512)]  # density on at most ~512 normals
        mu = sub[((sub @ sub.T) >= cos_w).sum(1).argmax()]
        for _ in range(20):
            members = rest[rest @ mu >= cos_w]
            mean = frechet_mean_s2(members)
            if not bool(mean.valid):
                break
            new = np.asarray(mean.mean, dtype=np.float64)
            done = float(new @ mu) > math.cos(1e-6)
            mu = new / np.linalg.norm(new)
            if done:
                break
        support = rest @ mu >= cos_w
        if support.sum() < need:
            break
        modes.append(mu)
        rest = rest[rest @ mu < math.cos(2 * math.radians(window_deg))]
    return modes


def _grasp_along(approach, points, finite, holdable, unit, normal_ok, g0, gripper, home,
                 settings, face_points) -> GraspResult:
    """The grasp search for one approach axis (unit, camera frame, into the surface);
    face_points: the surface points of that face around the handle (its plane bounds the
    insertion even where the view does not see the surface under the fingertips)."""
    hold = holdable & finite
    h_all = points[hold]
    spacing = 0.0
    if len(h_all) > 1:
        nn = knn_indices(h_all, min(SPACING_NEIGHBOUR + 1, len(h_all)))[:, -1]
        spacing = float(np.median(np.linalg.norm(h_all[nn] - h_all, axis=1)))
    m = settings.margin + settings.spacing_margin * spacing
    g = g0
    if settings.weight_by_facing:
        facing = np.clip(-(unit[hold] @ approach), 0.0, None) * normal_ok[hold]
        if facing.sum() > 1e-9:
            g = (facing[:, None] * points[hold]).sum(0) / facing.sum()
    if settings.snap_to_handle:  # a centroid in the air (bar on posts, U-shapes) -> the surface
        rel = points[hold] - g
        along = rel @ approach
        lateral = np.linalg.norm(rel - along[:, None] * approach, axis=1)
        # the front-most handle point on the centroid's line (within the point spacing of it)
        on_line = lateral <= max(lateral.min(), 1.5 * spacing, 1e-3) + 1e-12
        g = g + along[on_line].min() * approach

    # rotations over [0, pi) and depths from approach_depth down to min_depth
    K = max(1, int(math.ceil(180.0 / settings.rotation_step_deg - 1e-9)))
    angles = np.arange(K) * math.radians(settings.rotation_step_deg)
    n_steps = int(math.floor((settings.approach_depth - settings.min_depth)
                             / settings.depth_step + 1e-9))
    depths = settings.approach_depth - settings.depth_step * np.arange(n_steps + 1)
    if depths[-1] > settings.min_depth + 1e-12:
        depths = np.r_[depths, settings.min_depth]
    R = approach_frames(approach, home, angles)
    common = dict(grasp_point=g, approach=approach, margin=m, angles=angles,
                  widths=np.full(K, np.nan), depths=np.full(K, np.nan))

    # the cloud near g, in every rotated gripper frame (before the depth shift)
    L, t = gripper.finger_length, gripper.finger_thickness
    half_h, half_ph, half_pw = gripper.finger_height / 2, gripper.palm_height / 2, \
        gripper.palm_width / 2
    w_max = gripper.max_opening
    # only points that some gripper box can reach: a cylinder about the approach axis through g
    radial = math.hypot(max(w_max / 2 + t, half_pw) + m, max(half_h, half_ph) + m)
    rel = np.where(finite[:, None], points - g, 0.0)
    along = rel @ approach
    across = np.linalg.norm(rel - along[:, None] * approach, axis=1)
    local = np.flatnonzero(finite & (across <= radial)
                           & (along >= depths[-1] - L - gripper.palm_depth - m)
                           & (along <= depths[0] + m))
    is_hold = holdable[local]
    Q = (points[local] - g) @ R  # (K, M, 3): row i = R_k^T (p_i - g)
    ax, ay = np.abs(Q[..., 0]), np.abs(Q[..., 1])
    z = Q[..., 2][:, None, :] - depths[None, :, None]  # (K, D, M) z in the gripper frame
    in_slab = (ax <= half_h + m)[:, None, :] & (z >= -L - m) & (z <= m)  # fingers' x/z range
    # where a handle point between the fingers is held: within the pads' height and at least
    # contact_depth behind the fingertips (the margin only guards collisions: the pads do not
    # reach there)
    in_pads = in_slab & (ax <= half_h)[:, None, :] & (z <= -settings.contact_depth)
    palm_hit = ((ax <= half_ph + m) & (ay <= half_pw + m))[:, None, :] \
        & (z >= -L - gripper.palm_depth - m) & (z <= -L + m)
    palm_hit = palm_hit.any(-1)  # (K, D)

    def check(w, slab, pads, ay_):
        """At opening(s) w (slab.shape[:-1]): a point inside a finger box (grown by the margin),
        a non-handle point between the fingers (closing would grasp it), and the number of
        handle points held between the fingers (`pads`: where the pads overlap them)."""
        wv = w[..., None]
        fingers = (slab & (ay_ >= wv / 2 - m) & (ay_ <= wv / 2 + t + m)).any(-1)
        between = ay_ < wv / 2 - m
        return (fingers, (slab & between & ~is_hold).any(-1),
                (pads & between & is_hold).sum(-1))

    def good(w, slab, pads, ay_, palm):
        fingers, other, enclosed = check(w, slab, pads, ay_)
        return ~fingers & ~other & ~palm & (enclosed >= settings.min_enclosed_points)

    # the widest opening that keeps every non-handle point outside the gripper: the approach
    # state at each (rotation, depth); none (< 0) where the surface is between the fingertips
    ay_b = np.broadcast_to(ay[:, None, :], in_slab.shape)
    y_other = np.where(in_slab & ~is_hold, ay_b, np.inf).min(-1, initial=np.inf)  # (K, D)
    w_open = np.minimum(w_max, 2 * (y_other - t - m) - 1e-9)
    open_ok = (w_open >= 0) & good(np.maximum(w_open, 0.0), in_slab, in_pads, ay_b, palm_hit)
    plane = math.inf
    if len(face_points):  # fingertips a margin short of the face's plane (median depth)
        plane = float(np.median((face_points - g) @ approach))
        w_open = np.where((depths <= plane - m)[None, :], w_open, -1.0)
        open_ok &= (depths <= plane - m)[None, :]
    feasible = open_ok.any(1)
    if not feasible.any():
        blocked = _blocked(gripper, m, Q, is_hold, in_slab, ay_b, y_other, depths, plane)
        return _invalid(_why_not(gripper, m, settings, Q, is_hold, w_open, palm_hit,
                                 check(np.clip(w_open, 0.0, None), in_slab, in_pads, ay_b),
                                 blocked), **common)

    # per rotation: the deepest depth whose open state is clear, then bisect the width below it
    j = np.argmax(open_ok, axis=1)  # first True = deepest (depths decrease)
    rows = np.arange(K)
    slab_k, pads_k, palm_k = in_slab[rows, j], in_pads[rows, j], palm_hit[rows, j]
    lo, hi = np.zeros(K), np.where(feasible, w_open[rows, j], 0.0)
    for _ in range(max(1, int(math.ceil(math.log2(w_max / settings.width_resolution))))):
        mid = (lo + hi) / 2
        ok = good(mid, slab_k, pads_k, ay, palm_k)
        hi, lo = np.where(ok, mid, hi), np.where(ok, lo, mid)
    final_ok = feasible & good(hi, slab_k, pads_k, ay, palm_k)  # the returned width itself is clear
    widths = np.where(final_ok, hi, np.nan)
    depth_k = np.where(final_ok, depths[j], np.nan)
    common.update(widths=widths, depths=depth_k)
    if not final_ok.any():  # cannot happen: the open width is a clear upper bracket
        return _invalid("no width passed the final collision check", **common)

    # minimal width (within tolerance), then nearest home using the pi symmetry
    flip = np.diag([-1.0, -1.0, 1.0])
    dist_home = np.stack([rotation_distance(R, home), rotation_distance(R @ flip, home)], 1)
    best_flip = dist_home.argmin(1)
    best_dist = dist_home[rows, best_flip]
    w_best = np.nanmin(widths)
    cand = np.flatnonzero(final_ok & (widths <= w_best + settings.width_tolerance + 1e-12))
    k = cand[np.lexsort((widths[cand], best_dist[cand]))[0]]
    R_k = R[k] @ flip if best_flip[k] else R[k]
    angle = float(angles[k] + (math.pi if best_flip[k] else 0.0))
    T = np.asarray(make_transform(R_k, g + depth_k[k] * approach), dtype=np.float64)
    return GraspResult(valid=True, reason="", T_cam_gripper=T, width=float(widths[k]),
                       depth=float(depth_k[k]), angle=angle, home_distance=float(best_dist[k]),
                       **common)


def _blocked(gripper, m, Q, is_hold, in_slab, ay_b, y_other, depths, plane) -> str:
    """Why the fingers cannot pass the handle at any (rotation, depth), or "" when some state
    leaves a finger room: the handle stands too little off its face for the margin, or a
    surface is nearer the grasp point across the closing axis than a finger needs."""
    t = gripper.finger_thickness
    allowed = depths <= plane - m
    if not allowed.any():
        return (f"no feasible grasp: the approach face's plane lies {plane * 1000:.1f} mm past "
                f"the grasp point, less than min_depth + margin ({(depths[-1] + m) * 1000:.1f} "
                "mm): no room for the fingertips")
    room = np.where(allowed[None, :], y_other, -np.inf)
    if float(room.max()) >= t + m:  # some state leaves room: the handle's own span decides
        return ""
    k, d = np.unravel_index(int(np.argmax(room)), room.shape)
    i = int(np.argmin(np.where(in_slab[k, d] & ~is_hold, ay_b[k, d], np.inf)))
    along = float(Q[k, i, 2])  # the nearest blocking point past the grasp point g (m)
    where = (f"{-along * 1000:.1f} mm in front of the handle's front (an overhang?)"
             if along < 0 else f"{along * 1000:.1f} mm past the handle's front "
             "(min_depth too deep?)")
    return (f"no feasible grasp: the surface lies between the fingertips at every rotation and "
            f"depth: at best {float(room.max()) * 1000:.1f} mm of room from the grasp point "
            f"across the closing axis, a finger needs {(t + m) * 1000:.1f} mm (thickness "
            f"{t * 1000:.1f} + margin {m * 1000:.1f}); the nearest surface there lies {where}")


def _why_not(gripper, m, settings, Q, is_hold, w_open, palm_hit, checks,
             blocked: str = "") -> str:
    """A readable reason when no (rotation, depth) has a clear open state; `blocked`: the
    `_blocked` reason, given where no state leaves a finger room."""
    fingers, other, enclosed = checks
    # the narrowest span of the handle across the closing axis over all rotations
    h_pts = Q[:, is_hold, :]
    in_x = np.abs(h_pts[..., 0]) <= gripper.finger_height / 2 + m
    span = np.where(in_x, np.abs(h_pts[..., 1]), 0.0).max(-1, initial=0.0) * 2 + 2 * m
    need = float(span.min()) if span.size else 0.0
    if need > gripper.max_opening:
        return (f"handle too wide for the gripper: it needs an opening of at least "
                f"{need * 1000:.1f} mm, the gripper opens {gripper.max_opening * 1000:.1f} mm")
    if (w_open < 0).all():
        return blocked or ("no feasible grasp: the surface lies between the fingertips at "
                           "every rotation and depth (min_depth too deep?)")
    if palm_hit.all():
        return "no feasible grasp: the palm collides with the cloud at every rotation and depth"
    if (enclosed < settings.min_enclosed_points).all():
        return (f"no feasible grasp: fewer than {settings.min_enclosed_points} handle points "
                f"held between the fingers ({settings.contact_depth * 1000:g} mm or more behind "
                "the fingertips) at every rotation and depth")
    return ("no feasible grasp: the fingers collide with the cloud (or enclose non-handle "
            "points) at every rotation and depth")


def grasp_for_part(sample: dict, part_id: int, gripper: GripperModel | None = None,
                   home_orientation=None, settings: GraspSettings | None = None) -> GraspResult:
    """`select_grasp` on a view sample (points, normals, movable, holdable) for part k."""
    if part_id < 1:
        raise ValueError(f"part_id must be >= 1, got {part_id}")
    movable = np.asarray(sample["movable"]) == part_id
    holdable = np.asarray(sample["holdable"]) == part_id
    return select_grasp(sample["points"], sample["normals"], movable, holdable, gripper,
                        home_orientation, settings)
