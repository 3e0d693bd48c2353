"""A simulated GelSight-style sensor pair and the compliant gel coupling of a grasp.

Frames: the hand (gripper) frame H of `vitacman.perception.gripper` (z = approach, y = closing
axis, origin midway between the fingertips); the world frame W = the object frame (z up); the
handle link's frame L. Metres, radians, newtons.

- Pads: each finger's inner face (y = -w/2 facing +y, y = +w/2 facing -y) carries a grid of
  `rows x cols` markers over `pad_height` (along z, ending `pad_inset` short of the fingertip)
  x `pad_width` (along x).
- Activation (`close_on_surface`): each finger closes along its closing axis until its pad
  first touches the handle's collision geometry (signed distance <= 0, searched in
  `closing_step` increments); the markers then within `contact_threshold` of the surface are
  activated. Their positions are fixed in the handle frame from then on.
- Reading (`TactileSensor.read`): the activated markers expressed in the hand frame, plus
  Gaussian noise; minus the reference (the reading at grasp) it is the gel's shear field.
- Coupling (`GelCoupling`): a 6-DoF spring-damper between the kinematic hand and the handle,
  acting at the contact centre (the activated markers' centroid): force k (p_hand - p_handle)
  + c (v_hand - v_handle) at that point on the handle, torque k_r rotvec(R_hand R_handle^T
  at rest) + c_r (w_hand - w_handle). The gel deformation is that relative pose offset; the
  grasp slips when the shear, the twist or the force exceeds its limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SensorSettings:
    """Marker grid per pad, activation and noise (metres)."""

    rows: int = 10                  # markers along the pad's height (z)
    cols: int = 10                  # markers along the pad's width (x)
    pad_height: float = 0.018
    pad_width: float = 0.018
    pad_inset: float = 0.001        # pad ends this far short of the fingertip
    contact_threshold: float = 5e-4  # a marker this close to the surface at grasp is activated
    closing_step: float = 2e-4      # finger closing search increment
    noise_std: float = 2e-5         # Gaussian noise on every marker coordinate of a reading
    min_markers: int = 4            # fewer activated markers: the grasp holds nothing

    def __post_init__(self) -> None:
        if self.rows < 1 or self.cols < 1 or min(self.pad_height, self.pad_width) <= 0:
            raise ValueError(f"SensorSettings: bad marker grid {self}")
        if self.contact_threshold <= 0 or self.closing_step <= 0 or self.noise_std < 0:
            raise ValueError(f"SensorSettings: thresholds and steps must be positive: {self}")


@dataclass(frozen=True)
class GelSettings:
    """Stiffness and damping of the gel coupling and its slip limits."""

    stiffness: float = 10000.0        # N/m
    damping: float = 146.0            # N s/m
    angular_stiffness: float = 2.0    # N m/rad
    angular_damping: float = 0.05     # N m s/rad
    max_shear: float = 0.003          # m: larger relative displacement at the contact slips
    max_twist_deg: float = 20.0       # relative rotation that slips
    max_force: float = 15.0           # N: the friction limit of the pinch

    def __post_init__(self) -> None:
        if min(self.stiffness, self.angular_stiffness) <= 0 or \
                min(self.damping, self.angular_damping) < 0:
            raise ValueError(f"GelSettings: stiffness must be positive, damping >= 0: {self}")
        if min(self.max_shear, self.max_twist_deg, self.max_force) <= 0:
            raise ValueError(f"GelSettings: slip limits must be positive: {self}")


def pad_markers(width: float, settings: SensorSettings) -> tuple[np.ndarray, np.ndarray]:
    """Markers of both pads at finger opening `width`: positions (2 R C, 3) in the hand frame
    and the pad side (2 R C,) in {-1, +1} (the finger at y = side * w / 2)."""
    x = (np.arange(settings.cols) + 0.5) / settings.cols * settings.pad_width \
        - settings.pad_width / 2
    z = -settings.pad_inset - (np.arange(settings.rows) + 0.5) / settings.rows \
        * settings.pad_height
    xx, zz = (a.ravel() for a in np.meshgrid(x, z, indexing="xy"))
    side = np.repeat([-1.0, 1.0], xx.size)
    points = np.c_[np.tile(xx, 2), side * width / 2, np.tile(zz, 2)]
    return points, side


class ConvexSurface:
    """The union of convex collision hulls (a link's), as outward face planes in the link frame.

    Signed distance of a point: for each hull max_f (n_f . p - d_f) (exact inside a hull and
    where the nearest feature is a face, a lower bound elsewhere), then the minimum over hulls.
    """

    def __init__(self, hulls: list[tuple[np.ndarray, np.ndarray]]) -> None:
        """hulls: (vertices (V, 3), triangles (F, 3)) per convex hull, in the link frame."""
        if not hulls:
            raise ValueError("ConvexSurface needs at least one convex hull")
        planes = [self._planes(v, f) for v, f in hulls]
        width = max(len(p) for p in planes)
        padded = np.zeros((len(planes), width, 4))
        padded[..., 3] = np.inf  # padding planes: n = 0, d = inf -> -inf, never the maximum
        for i, p in enumerate(planes):
            padded[i, :len(p)] = p
        self.normals, self.offsets = padded[..., :3], padded[..., 3]
        self.vertices = np.concatenate([np.asarray(v, np.float64) for v, _ in hulls])

    @staticmethod
    def _planes(vertices, triangles) -> np.ndarray:
        v = np.asarray(vertices, np.float64)
        tri = v[np.asarray(triangles, np.int64)]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        norm = np.linalg.norm(n, axis=1)
        keep = norm > 1e-12 * max(1.0, float(np.abs(v).max()) ** 2)
        n = n[keep] / norm[keep, None]
        n *= np.sign(((tri[keep, 0] - v.mean(0)) * n).sum(1, keepdims=True) + 1e-300)
        return np.c_[n, (n * tri[keep, 0]).sum(1)]

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) points in the link frame -> (...) signed distances (negative inside)."""
        p = np.asarray(points, np.float64)
        per_plane = np.einsum("...k,hfk->...hf", p, self.normals) - self.offsets
        return per_plane.max(-1).min(-1)


def link_surface(link) -> ConvexSurface:
    """The ConvexSurface of a SAPIEN link's convex-mesh collision shapes, in the link frame."""
    hulls = []
    for shape in link.collision_shapes:
        if not hasattr(shape, "get_vertices"):
            raise ValueError(f"link {link.name}: collision shape {type(shape).__name__} is not a "
                             "convex mesh")
        T = shape.local_pose.to_transformation_matrix().astype(np.float64)
        v = shape.get_vertices().astype(np.float64) * shape.scale
        hulls.append((v @ T[:3, :3].T + T[:3, 3], shape.get_triangles()))
    if not hulls:
        raise ValueError(f"link {link.name} has no collision geometry")
    return ConvexSurface(hulls)


@dataclass(frozen=True)
class Contact:
    """The pads closed on a surface: activated markers (M, 3) in the hand frame at grasp
    (positions of the closed pads), their pad side (M,), how far each finger closed (2,)
    (NaN where it touched nothing), and the reason there is no usable contact ("" if any)."""

    markers_hand: np.ndarray
    side: np.ndarray
    closing: np.ndarray
    reason: str

    @property
    def ok(self) -> bool:
        return not self.reason


def close_on_surface(surface: ConvexSurface, T_link_hand: np.ndarray, width: float,
                     settings: SensorSettings) -> Contact:
    """Close both fingers from opening `width` onto `surface` and activate the touching markers.

    T_link_hand (4, 4): the hand pose in the surface's link frame. Each finger moves inwards
    (at most to the centre) until its pad's nearest marker reaches the surface.
    """
    markers, side = pad_markers(width, settings)
    offsets = np.arange(0.0, width / 2 + 1e-12, settings.closing_step)  # (K,)
    moved = markers[None].repeat(len(offsets), 0)
    moved[..., 1] -= side[None] * offsets[:, None]  # (K, M, 3) pads closing in the hand frame
    dist = surface.signed_distance(moved @ T_link_hand[:3, :3].T + T_link_hand[:3, 3])
    closing = np.full(2, np.nan)
    active = np.zeros(len(markers), bool)
    final = markers.copy()
    for i, s in enumerate((-1.0, 1.0)):
        on_pad = side == s
        touching = np.nonzero(dist[:, on_pad].min(1) <= 0.0)[0]
        if touching.size:
            k = touching[0]
            closing[i] = offsets[k]
            active[on_pad] = dist[k, on_pad] <= settings.contact_threshold
            final[on_pad] = moved[k, on_pad]
    n = int(active.sum())
    if np.isnan(closing).all():
        reason = "no activated markers: neither pad touches the handle"
    elif n < settings.min_markers:
        reason = f"no stable contact: {n} activated markers (< {settings.min_markers})"
    elif np.isnan(closing).any():
        reason = "no pinch: only one pad touches the handle"
    else:
        reason = ""
    return Contact(final[active], side[active], closing, reason)


class TactileSensor:
    """Activated markers fixed in the handle frame, read in the hand frame.

    reference (M, 3): the reading at grasp (hand frame); `read(T_world_hand, T_world_handle)`
    -> (M, 3) current positions in the hand frame with noise; displacement = read - reference.
    """

    def __init__(self, contact: Contact, T_world_hand: np.ndarray, T_world_handle: np.ndarray,
                 noise_std: float, rng: np.random.Generator) -> None:
        if not contact.ok:
            raise ValueError(f"no tactile contact: {contact.reason}")
        self.reference = contact.markers_hand.copy()
        T_handle_hand = np.linalg.inv(T_world_handle) @ T_world_hand
        self.markers_handle = self.reference @ T_handle_hand[:3, :3].T + T_handle_hand[:3, 3]
        self.noise_std = float(noise_std)
        self.rng = rng

    def read(self, T_world_hand: np.ndarray, T_world_handle: np.ndarray) -> np.ndarray:
        T = np.linalg.inv(T_world_hand) @ T_world_handle  # T_hand_handle
        markers = self.markers_handle @ T[:3, :3].T + T[:3, 3]
        if self.noise_std > 0:
            markers = markers + self.rng.normal(0.0, self.noise_std, markers.shape)
        return markers


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for two (3,) vectors (np.cross costs ~20x more on single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """Axis * angle (3,) of a rotation matrix (3, 3), angle in [0, pi]."""
    cos = min(1.0, max(-1.0, (R[0, 0] + R[1, 1] + R[2, 2] - 1.0) / 2.0))
    angle = math.acos(cos)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-9:
        return 0.5 * w
    if np.pi - angle < 1e-6:  # near pi the skew part vanishes: the axis from R + I
        axis = np.sqrt(np.clip((np.diag(R) + 1.0) / 2.0, 0.0, None))
        k = int(np.argmax(axis))
        axis = (R[:, k] + np.eye(3)[k]) / (2.0 * axis[k])
        return angle * axis / np.linalg.norm(axis)
    return angle * w / (2.0 * math.sin(angle))


@dataclass
class GelState:
    """One substep's gel deformation: shear (m, at the contact centre), twist (rad), force (N)
    and torque (N m) on the handle, world frame."""

    shear: float
    twist: float
    force: np.ndarray
    torque: np.ndarray

    def slip_reason(self, settings: GelSettings) -> str:
        if self.shear > settings.max_shear:
            return f"slip: shear {self.shear * 1e3:.2f} mm > {settings.max_shear * 1e3:.2f} mm"
        if self.twist > np.deg2rad(settings.max_twist_deg):
            return (f"slip: twist {np.rad2deg(self.twist):.1f} deg > "
                    f"{settings.max_twist_deg:.1f} deg")
        norm = math.sqrt(self.force @ self.force)
        if norm > settings.max_force:
            return f"slip: force {norm:.1f} N > {settings.max_force:.1f} N"
        return ""


class GelCoupling:
    """The spring-damper between the kinematic hand and the grasped handle link.

    At rest (the grasp) the handle sits at T_hand_handle_rest; `contact_hand` (3,) is the
    contact centre in the hand frame, `contact_handle` the same point in the handle frame.
    """

    def __init__(self, T_world_hand: np.ndarray, T_world_handle: np.ndarray,
                 contact_hand: np.ndarray, settings: GelSettings) -> None:
        self.settings = settings
        self.T_hand_handle_rest = np.linalg.inv(T_world_hand) @ T_world_handle
        self.contact_hand = np.asarray(contact_hand, np.float64)
        T_handle_hand = np.linalg.inv(self.T_hand_handle_rest)
        self.contact_handle = T_handle_hand[:3, :3] @ self.contact_hand + T_handle_hand[:3, 3]

    def wrench(self, T_world_hand, v_hand, w_hand, T_world_handle, v_handle_com, w_handle,
               com_world) -> tuple[np.ndarray, GelState]:
        """(contact point on the handle (3,) world, GelState with the force and torque that
        the gel applies there). v_hand / w_hand: the hand origin's linear and angular velocity;
        v_handle_com / w_handle: the handle body's centre-of-mass velocity and angular
        velocity; com_world: its centre of mass."""
        s = self.settings
        p_hand = T_world_hand[:3, :3] @ self.contact_hand + T_world_hand[:3, 3]
        p_handle = T_world_handle[:3, :3] @ self.contact_handle + T_world_handle[:3, 3]
        R_rest = T_world_hand[:3, :3] @ self.T_hand_handle_rest[:3, :3]
        rotvec = rotation_vector(R_rest @ T_world_handle[:3, :3].T)
        v_rel = (v_hand + cross3(w_hand, p_hand - T_world_hand[:3, 3])
                 - v_handle_com - cross3(w_handle, p_handle - com_world))
        offset = p_hand - p_handle
        force = s.stiffness * offset + s.damping * v_rel
        torque = s.angular_stiffness * rotvec + s.angular_damping * (w_hand - w_handle)
        return p_handle, GelState(math.sqrt(offset @ offset), math.sqrt(rotvec @ rotvec),
                                  force, torque)
