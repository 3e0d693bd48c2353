"""A synthetic capture rendered by SAPIEN in exactly the Orbbec format.

A colour camera and a depth camera, offset by a known D2C transform, render the same object;
each undistorted render is pushed through its camera's distortion model with OpenCV (every
distorted pixel samples the render where its undistorted ray lands: bilinear for colour,
nearest for depth), and the capture is written as `color.png` (8-bit RGB), `depth.png` (16-bit,
millimetres, 0 = none) and `camera.ini` (Orbbec layout, see `vitacman.capture.orbbec`).

Each render covers a canvas larger than its image by a margin, with the same focal length, so
the pixels that distortion pulls in from outside the frame exist. The colour camera's own
undistorted depth (the margin cropped off) is the reference a registration must reproduce;
its movable/holdable part-id images and the joints in its frame are the ground truth of the
inference pipeline (`vitacman.capture.ground_truth`, written beside the capture).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from vitacman.capture.ground_truth import CaptureGroundTruth, JointTruth, write_ground_truth
from vitacman.capture.images import write_color, write_depth
from vitacman.capture.orbbec import CameraParams, write_orbbec_ini
from vitacman.capture.registration import distort_maps
from vitacman.geometry import Intrinsics


def femto_like_T_color_depth() -> np.ndarray:
    """A Femto Bolt-like D2C: depth camera ~32 mm to the colour camera's right, tilted ~6 deg
    down about x (the real sensor's tilt), a little yaw."""
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [6.0, -0.4, 0.2], degrees=True).as_matrix()
    T[:3, 3] = [-0.0321, -0.0020, 0.0039]
    return T


@dataclass
class SyntheticCaptureSpec:
    """Image sizes and vertical fields of view (rad) of the colour and depth cameras (a Femto
    Bolt's 1280x720 colour and 640x576 NFOV depth, halved by default), their distortion in
    OpenCV order (k1, k2, p1, p2, k3, k4, k5, k6) and T_color_depth (metres)."""

    color_width: int = 640
    color_height: int = 360
    color_fovy: float = np.deg2rad(59.0)
    depth_width: int = 320
    depth_height: int = 288
    depth_fovy: float = np.deg2rad(65.0)
    color_distortion: tuple = (0.076, -0.104, 1.6e-4, -1.4e-5, 0.043, 0.0, 0.0, 0.0)
    depth_distortion: tuple = (0.35, -0.06, 1.0e-4, 2.0e-4, 0.012, 0.37, -0.03, 0.024)
    T_color_depth: np.ndarray = field(default_factory=femto_like_T_color_depth)


@dataclass
class SyntheticCapture:
    """The capture as written (distorted rgb, depth in metres) with its camera, the colour
    camera's own undistorted render as reference (rgb, depth in metres, 0 = nothing) and the
    ground truth in that undistorted colour frame (part-id images, joints)."""

    rgb: np.ndarray
    depth: np.ndarray
    camera: CameraParams
    reference_rgb: np.ndarray
    reference_depth: np.ndarray
    ground_truth: CaptureGroundTruth
    paths: dict[str, Path] = field(default_factory=dict)


def _margin(intr: Intrinsics, distortion: np.ndarray) -> int:
    """Pixels beyond the image that the distorted image samples from its undistorted render."""
    mx, my = distort_maps(intr, distortion)
    ok = mx > -1e5
    over = max(-mx[ok].min(), mx[ok].max() - (intr.width - 1),
               -my[ok].min(), my[ok].max() - (intr.height - 1), 0.0)
    return int(np.ceil(over)) + 2


class _Camera:
    """One simulated camera: intrinsics of the distorted image, the padded render's scene."""

    def __init__(self, model, width: int, height: int, fovy: float, distortion, settings):
        from vitacman import sim

        f = 0.5 * height / np.tan(0.5 * fovy)
        nominal = Intrinsics(f, f, (width - 1) / 2.0, (height - 1) / 2.0, width, height)
        self.distortion = np.asarray(distortion, dtype=np.float64)
        self.margin = m = _margin(nominal, self.distortion)
        render = sim.RenderSettings(shader=settings.shader, spp=settings.spp,
                                    denoiser=settings.denoiser, width=width + 2 * m,
                                    height=height + 2 * m,
                                    fovy=2.0 * np.arctan((height + 2 * m) / (2.0 * f)),
                                    near=settings.near, far=settings.far)
        self.scene = sim.ArticulatedScene(model, render)
        self.size = (width, height)

    def render(self, T_world_cam: np.ndarray) -> tuple[dict, Intrinsics]:
        out = self.scene.render(T_world_cam)
        K = out["intrinsics"].astype(np.float64)
        m = self.margin
        w, h = self.size
        return out, Intrinsics(K[0, 0], K[1, 1], K[0, 2] - m, K[1, 2] - m, w, h)

    def distort(self, out: dict, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
        K_pad = intr.K.copy()
        K_pad[:2, 2] += self.margin
        mx, my = distort_maps(intr, self.distortion, K_source=K_pad)
        rgb = cv2.remap(out["rgb"], mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        depth = cv2.remap(out["depth"], mx, my, cv2.INTER_NEAREST,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        return rgb, depth

    def crop(self, image: np.ndarray) -> np.ndarray:
        m, (w, h) = self.margin, self.size
        return image[m:m + h, m:m + w]


def render_synthetic_capture(model, qpos, T_world_color: np.ndarray,
                             spec: SyntheticCaptureSpec | None = None,
                             render_settings=None) -> SyntheticCapture:
    """Render `model` at joint state `qpos` from a colour camera at T_world_color (OpenCV
    camera -> world) and the depth camera at T_world_depth = T_world_color @ T_color_depth
    (a depth-frame point p lands at T_color_depth p in the colour frame). Needs a SAPIEN
    renderer (`vitacman.sim.check_rendering`)."""
    from vitacman import sim

    spec = spec or SyntheticCaptureSpec()
    settings = render_settings or sim.RenderSettings()
    sim.configure_renderer(settings)
    color_cam = _Camera(model, spec.color_width, spec.color_height, spec.color_fovy,
                        spec.color_distortion, settings)
    depth_cam = _Camera(model, spec.depth_width, spec.depth_height, spec.depth_fovy,
                        spec.depth_distortion, settings)
    T_color_depth = np.asarray(spec.T_color_depth, dtype=np.float64)
    T_world_depth = np.asarray(T_world_color, dtype=np.float64) @ T_color_depth
    for cam in (color_cam, depth_cam):
        cam.scene.set_qpos(np.asarray(qpos, dtype=np.float64))
    c_out, c_intr, truth = _render_with_truth(color_cam, model, qpos, T_world_color)
    d_out, d_intr = depth_cam.render(T_world_depth)
    rgb, _ = color_cam.distort(c_out, c_intr)
    _, depth = depth_cam.distort(d_out, d_intr)
    depth = np.round(depth * 1000.0) / 1000.0  # what a 16-bit millimetre PNG holds
    camera = CameraParams(c_intr, d_intr, color_cam.distortion, depth_cam.distortion,
                          T_color_depth, depth_scale=0.001)
    return SyntheticCapture(rgb, depth.astype(np.float32), camera,
                            color_cam.crop(c_out["rgb"]).copy(),
                            color_cam.crop(c_out["depth"]).copy(), truth)


def _render_with_truth(cam: _Camera, model, qpos, T_world_color: np.ndarray):
    """The colour camera's render through `sim.render_view` (part-id images, joints in the
    camera frame): (render dict, intrinsics of the image, ground truth)."""
    from vitacman import sim
    from vitacman.sim.views import JOINT_CODES

    view, _ = sim.render_view(cam.scene, np.asarray(qpos, dtype=np.float64), T_world_color,
                              np.random.default_rng(0),
                              sim.ViewSettings(max_points=1, min_visible_points=0))
    if view is None:  # no movable part at all: a plain render, empty truth
        out, intr = cam.render(T_world_color)
        zeros = np.zeros(out["depth"].shape, np.int16)
        return out, intr, CaptureGroundTruth(cam.crop(zeros), cam.crop(zeros), {})
    K = view["intrinsics"].astype(np.float64)
    m, (w, h) = cam.margin, cam.size
    intr = Intrinsics(K[0, 0], K[1, 1], K[0, 2] - m, K[1, 2] - m, w, h)
    names = {code: name for name, code in JOINT_CODES.items()}
    joints = {k: JointTruth(k, names[int(view["joint_type"][k - 1])],
                            view["joint_axis"][k - 1].astype(np.float64),
                            view["joint_origin"][k - 1].astype(np.float64),
                            int(view["open_sign"][k - 1]))
              for k in range(1, len(view["joint_type"]) + 1)}
    truth = CaptureGroundTruth(cam.crop(view["movable_image"]).copy(),
                               cam.crop(view["holdable_image"]).copy(), joints)
    return {"rgb": view["rgb"], "depth": view["depth"]}, intr, truth


def write_synthetic_capture(capture: SyntheticCapture, out_dir: str | Path,
                            stem: str = "") -> dict[str, Path]:
    """Write color.png, depth.png (16-bit mm), camera.ini and the ground truth
    (ground_truth.json, gt_movable.png, gt_holdable.png) into `out_dir`; returns the paths
    (also stored on `capture.paths`)."""
    out_dir = Path(out_dir)
    paths = {"color": write_color(out_dir / f"{stem}color.png", capture.rgb),
             "depth": write_depth(out_dir / f"{stem}depth.png", capture.depth, 0.001),
             "camera": write_orbbec_ini(out_dir / f"{stem}camera.ini", capture.camera),
             "ground_truth": write_ground_truth(capture.ground_truth, out_dir, stem)}
    capture.paths = paths
    return paths
