"""One tactile rollout: grasp a part's handle, run a controller at 50 Hz, judge the opening.

World frame = the object frame (z up, fixed root, front -x). The hand is kinematic: each
control tick the controller sets its target; across the tick's physics substeps the hand
moves linearly there and the gel coupling (`vitacman.sim.tactile.GelCoupling`) pushes the
grasped handle link, so the articulated joint's physics decides how the object moves.

Outcome: success once the joint opened (from its closed state, towards its farther limit) by
the target: revolute min(`revolute_angle`, `max_fraction` x range), prismatic
`prismatic_fraction` x range (or `prismatic_distance` when set, capped likewise), without
losing the grasp. Failures: no contact at grasp, slip (gel shear, twist or force over its
limit), stuck (the controller's own detection), step budget.
"""

from __future__ import annotations

import io
import math
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from vitacman.assets import ObjectModel
from vitacman.control.controller import build_controller
from vitacman.control.physics import ObjectPhysics, PhysicsSettings
from vitacman.data._atomic import write_bytes_atomic
from vitacman.geometry import joint_direction
from vitacman.perception.gripper import GripperModel
from vitacman.sim.sampling import closed_state, look_at
from vitacman.sim.scene import ArticulatedScene, RenderSettings
from vitacman.sim.tactile import (
    GelCoupling,
    GelSettings,
    SensorSettings,
    TactileSensor,
    close_on_surface,
    link_surface,
    pad_markers,
    rotation_vector,
)
from vitacman.sim.views import opening_step


@dataclass(frozen=True)
class SuccessSettings:
    """Opening targets (rad, fraction of the range, metres)."""

    revolute_angle: float = float(np.pi / 3)
    max_fraction: float = 0.9
    prismatic_fraction: float = 0.25
    prismatic_distance: float | None = None

    def target(self, joint_type: str, room: float) -> float:
        cap = self.max_fraction * room
        if joint_type == "revolute":
            return min(self.revolute_angle, cap)
        if self.prismatic_distance is not None:
            return min(self.prismatic_distance, cap)
        return min(self.prismatic_fraction * room, cap)


@dataclass(frozen=True)
class RolloutConfig:
    """Everything a rollout reads (the `control` config node, see conf/control/default.yaml)."""

    physics: PhysicsSettings = field(default_factory=PhysicsSettings)
    sensor: SensorSettings = field(default_factory=SensorSettings)
    gel: GelSettings = field(default_factory=GelSettings)
    success: SuccessSettings = field(default_factory=SuccessSettings)
    controllers: Mapping = field(default_factory=lambda: {"tacman": {}, "open_loop": {},
                                                          "oracle": {}})
    max_steps: int = 3000
    seed: int = 0

    @classmethod
    def from_mapping(cls, cfg: Mapping) -> RolloutConfig:
        """From a plain mapping with keys physics, sensor, gel, success, controllers,
        max_steps, seed (unknown keys are an error)."""
        cfg = dict(cfg)
        known = {f.name for f in fields(cls)}
        unknown = set(cfg) - known
        if unknown:
            raise ValueError(f"unknown control config keys: {sorted(unknown)}")
        parts = {"physics": PhysicsSettings, "sensor": SensorSettings, "gel": GelSettings,
                 "success": SuccessSettings}
        kwargs = {k: parts[k](**(cfg[k] or {})) for k in parts if k in cfg}
        if "controllers" in cfg:
            kwargs["controllers"] = {k: dict(v or {}) for k, v in cfg["controllers"].items()}
        for k in ("max_steps", "seed"):
            if k in cfg:
                kwargs[k] = int(cfg[k])
        return cls(**kwargs)


@dataclass
class RolloutResult:
    """success; reason ("" on success); opening (rad | m from closed) and its fraction of the
    range; target; steps (control ticks); sim_time and wall_time (s); max gel shear (m),
    twist (rad) and force (N); recoveries; initial_error_deg (initial direction vs the true
    opening direction at the contact); markers (activated)."""

    success: bool
    reason: str
    controller: str
    joint_type: str
    opening: float = 0.0
    opening_fraction: float = 0.0
    target: float = 0.0
    steps: int = 0
    sim_time: float = 0.0
    wall_time: float = 0.0
    max_shear: float = 0.0
    max_twist: float = 0.0
    max_force: float = 0.0
    recoveries: int = 0
    initial_error_deg: float = float("nan")
    markers: int = 0

    def as_dict(self) -> dict:
        return asdict(self)


class Recorder:
    """Frames of a rollout: the scene from a fixed camera (a box model of the gripper) and,
    beside it, both pads' marker grids with each activated marker's displacement arrow (hand
    frame, the pad plane: x across the pad, z along the approach; drawn `arrow_gain` times
    larger) and the controller's mode; `save` writes a looping GIF (Pillow).

    width, height: the scene's pixels (the pads' panels add height // 2 to the width)."""

    def __init__(self, every: int = 10, width: int = 640, height: int = 480,
                 arrow_gain: float = 5.0) -> None:
        self.every = int(every)
        self.width, self.height = int(width), int(height)
        self.arrow_gain = float(arrow_gain)
        self.frames: list[np.ndarray] = []

    def frame(self, scene_rgb: np.ndarray, reference: np.ndarray, side: np.ndarray,
              markers: np.ndarray, sensor: SensorSettings, caption: str) -> np.ndarray:
        """One frame (height, width + height // 2, 3) uint8: the scene and the two pads.
        reference, markers (M, 3): activated markers at grasp and now (hand frame); side (M,)."""
        from PIL import Image, ImageDraw

        panel = self.height // 2
        image = Image.new("RGB", (self.width + panel, self.height), (255, 255, 255))
        image.paste(Image.fromarray(scene_rgb).resize((self.width, self.height)), (0, 0))
        draw = ImageDraw.Draw(image)
        grid, grid_side = pad_markers(0.0, sensor)
        scale = 0.8 * panel / max(sensor.pad_width, sensor.pad_height)
        for i, s in enumerate((-1.0, 1.0)):
            cx, cy = self.width + panel / 2, panel * (i + 0.5)

            def pixel(p, cx=cx, cy=cy):  # pad plane (x, z) -> panel pixel
                return (cx + scale * p[0],
                        cy + scale * (p[2] + sensor.pad_inset + sensor.pad_height / 2))

            draw.rectangle([self.width + 2, panel * i + 2, self.width + panel - 2,
                            panel * (i + 1) - 2], outline=(120, 120, 120))
            draw.text((self.width + 6, panel * i + 4), f"pad {'-+'[i]}y", fill=(0, 0, 0))
            for g in grid[grid_side == s]:
                x, y = pixel(g)
                draw.ellipse([x - 1.5, y - 1.5, x + 1.5, y + 1.5], fill=(190, 190, 190))
            for r, m in zip(reference[side == s], markers[side == s], strict=True):
                x0, y0 = pixel(r)
                x1, y1 = pixel(r + self.arrow_gain * (m - r))
                draw.ellipse([x0 - 2, y0 - 2, x0 + 2, y0 + 2], fill=(30, 90, 200))
                draw.line([x0, y0, x1, y1], fill=(220, 40, 40), width=2)
        draw.text((8, 8), caption, fill=(0, 0, 0))
        return np.asarray(image)

    def save(self, path: str | Path, fps: float = 10.0) -> Path:
        from PIL import Image

        if not self.frames:
            raise ValueError(f"no frames recorded for {path}")
        images = [Image.fromarray(f) for f in self.frames]
        buf = io.BytesIO()
        images[0].save(buf, format="GIF", save_all=True, append_images=images[1:],
                       duration=int(1000 / fps), loop=0)
        return write_bytes_atomic(path, buf.getvalue())


class RolloutWorld:
    """One object's SAPIEN scene with rollout physics, reused across rollouts."""

    def __init__(self, model: ObjectModel, config: RolloutConfig,
                 render: RenderSettings | None = None) -> None:
        self.model = model
        self.config = config
        self.scene = ArticulatedScene(model, render or RenderSettings(width=320, height=240))
        self.physics = ObjectPhysics(self.scene, config.physics)
        joints = [j.name for j in self.scene.articulation.get_active_joints()]
        self.qpos_index = [joints.index(p.joint_name) for p in model.movable_parts]
        self.joints = {j.name: j for j in self.scene.articulation.get_active_joints()}
        self._gripper_actor = None
        self._video_camera = None

    def part_qpos(self, part_id: int) -> float:
        return float(self.scene.articulation.get_qpos()[self.qpos_index[part_id - 1]])

    def joint_world(self, part_id: int, sign: float) -> dict:
        """The part's joint now: type, axis (SAPIEN's joint x axis = +q), origin, sign."""
        part = self.model.part(part_id)
        T = self.joints[part.joint_name].get_global_pose().to_transformation_matrix()
        return {"type": part.joint_type, "axis": T[:3, 0].astype(np.float64),
                "origin": T[:3, 3].astype(np.float64), "sign": sign}

    def show_gripper(self, gripper: GripperModel, width: float, T_world_hand: np.ndarray):
        """A visual-only box model of the gripper at the hand pose (for recordings)."""
        import sapien

        if self._gripper_actor is None:
            builder = self.scene.scene.create_actor_builder()
            for lo, hi in gripper.boxes(min(width, gripper.max_opening)):
                builder.add_box_visual(sapien.Pose((lo + hi) / 2), (hi - lo) / 2,
                                       sapien.render.RenderMaterial(base_color=[0.9, 0.3, 0.2,
                                                                                1.0]))
            self._gripper_actor = builder.build_kinematic(name="gripper")
        self._gripper_actor.set_pose(sapien.Pose(T_world_hand.astype(np.float32)))

    def video_rgb(self, width: int, height: int) -> np.ndarray:
        """(height, width, 3) uint8 from `camera_pose` (a camera of its own, made once)."""
        import sapien

        from vitacman.sim.scene import CV_TO_SAPIEN

        if self._video_camera is None:
            self._video_camera = self.scene.scene.add_camera("video", width, height,
                                                             np.deg2rad(50.0), 0.01, 10.0)
        self._video_camera.entity.set_pose(sapien.Pose(self.camera_pose() @ CV_TO_SAPIEN))
        self.scene.scene.update_render()
        self._video_camera.take_picture()
        rgb = self._video_camera.get_picture("Color")[..., :3]
        return np.clip(rgb * 255.0 + 0.5, 0, 255).astype(np.uint8)

    def camera_pose(self) -> np.ndarray:
        """A fixed camera in front, to the left and above the object."""
        bounds = self.scene.bounds()
        centre = bounds.mean(0)
        diagonal = float(np.linalg.norm(bounds[1] - bounds[0]))
        return look_at(centre + diagonal * np.array([-1.1, -0.7, 0.5]), centre)


def _pose(link) -> np.ndarray:
    return link.entity_pose.to_transformation_matrix().astype(np.float64)


def run_rollout(model: ObjectModel | RolloutWorld, part_id: int, T_world_hand: np.ndarray,
                width: float, direction_world: np.ndarray, controller: str,
                config: RolloutConfig | None = None, gripper: GripperModel | None = None,
                recorder: Recorder | None = None) -> RolloutResult:
    """Grasp part k at T_world_hand (4, 4) with finger opening `width` and run `controller`
    ("tacman" | "open_loop" | "oracle") from the initial direction (3,) (world frame).

    Pass a RolloutWorld instead of the model to reuse its scene. The joint starts closed."""
    start = time.perf_counter()
    world = model if isinstance(model, RolloutWorld) else RolloutWorld(model, config
                                                                       or RolloutConfig())
    config = config or world.config
    gripper = gripper or GripperModel()
    model = world.model
    part = model.part(part_id)
    if controller not in config.controllers:
        raise ValueError(f"controller {controller!r} has no config; configured: "
                         f"{sorted(config.controllers)}")
    q0 = closed_state(model)
    world.physics.reset(q0)
    q_start = float(q0[part_id - 1])
    sign, room = opening_step(q_start, part.lower, part.upper, np.inf)
    target = config.success.target(part.joint_type, room)
    result = RolloutResult(False, "", controller, part.joint_type, target=target)

    T_hand = np.array(T_world_hand, np.float64)
    candidates = [n for h in model.handles_of(part_id) for n in h.links] or list(part.links)
    surfaces = {n: link_surface(world.scene.links[n]) for n in candidates}

    def distance(name: str) -> float:
        T_link_hand = np.linalg.inv(_pose(world.scene.links[name])) @ T_hand
        return float(surfaces[name].signed_distance(T_link_hand[:3, 3]))

    grasped = min(candidates, key=distance)
    link = world.scene.links[grasped]
    T_handle = _pose(link)
    contact = close_on_surface(surfaces[grasped], np.linalg.inv(T_handle) @ T_hand, width,
                               config.sensor)
    result.markers = len(contact.markers_hand)
    if not contact.ok:
        result.reason = contact.reason
        result.wall_time = time.perf_counter() - start
        return result

    rng = np.random.default_rng(config.seed)
    sensor = TactileSensor(contact, T_hand, T_handle, config.sensor.noise_std, rng)
    centre_hand = contact.markers_hand.mean(0)
    coupling = GelCoupling(T_hand, T_handle, centre_hand, config.gel)
    joint = world.joint_world(part_id, sign)
    centre_world = T_hand[:3, :3] @ centre_hand + T_hand[:3, 3]
    truth = joint_direction(part.joint_type, joint["axis"], joint["origin"], centre_world, sign)
    d0 = np.asarray(direction_world, np.float64)
    result.initial_error_deg = float(np.degrees(np.arccos(np.clip(
        truth @ d0 / max(np.linalg.norm(d0) * np.linalg.norm(truth), 1e-12), -1.0, 1.0))))
    ctrl = build_controller(controller, config.controllers[controller], contact.markers_hand,
                            T_hand, d0, joint)

    substeps, dt = config.physics.substeps, config.physics.dt
    dt_control = dt * substeps
    com_local = link.cmass_local_pose.p.astype(np.float64)
    zero = np.zeros(3, np.float32)
    def record(reading: np.ndarray, step: int) -> None:
        world.show_gripper(gripper, width, T_hand)
        seconds = step / config.physics.control_hz
        caption = (f"{controller} ({getattr(ctrl, 'mode', '')})  t = {seconds:.1f} s  opening "
                   f"{result.opening / target if target else 0.0:.0%} of the target")
        recorder.frames.append(recorder.frame(world.video_rgb(recorder.width, recorder.height),
                                              sensor.reference, contact.side, reading,
                                              config.sensor, caption))

    for step in range(config.max_steps):
        reading = sensor.read(T_hand, T_handle)
        if recorder is not None and step % recorder.every == 0:
            record(reading, step)
        T_new = ctrl.step(reading).copy()
        if ctrl.failure:
            result.reason = ctrl.failure
            break
        v_hand = (T_new[:3, 3] - T_hand[:3, 3]) / dt_control
        w_hand = rotation_vector(T_new[:3, :3] @ T_hand[:3, :3].T) / dt_control
        T_sub = T_new.copy()
        for sub in range(substeps):
            T_sub[:3, 3] = T_hand[:3, 3] + (sub + 1) / substeps * (T_new[:3, 3] - T_hand[:3, 3])
            T_handle = _pose(link)
            com = T_handle[:3, :3] @ com_local + T_handle[:3, 3]
            point, gel = coupling.wrench(T_sub, v_hand, w_hand, T_handle,
                                         np.asarray(link.linear_velocity, np.float64),
                                         np.asarray(link.angular_velocity, np.float64), com)
            result.max_shear = max(result.max_shear, gel.shear)
            result.max_twist = max(result.max_twist, gel.twist)
            result.max_force = max(result.max_force, math.sqrt(gel.force @ gel.force))
            slip = gel.slip_reason(config.gel)
            if slip:
                result.reason = slip
                break
            link.add_force_at_point(gel.force.astype(np.float32), point.astype(np.float32))
            link.add_force_torque(zero, gel.torque.astype(np.float32))
            world.physics.step()
        T_hand, T_handle = T_new, _pose(link)
        result.steps = step + 1
        result.opening = sign * (world.part_qpos(part_id) - q_start)
        if result.reason:
            break
        if result.opening >= target:
            result.success = True
            break
    else:
        result.reason = f"step budget: {config.max_steps} ticks without reaching the target"
    if recorder is not None:
        record(sensor.read(T_hand, T_handle), result.steps)
    result.recoveries = ctrl.recoveries
    result.opening_fraction = result.opening / room if room > 0 else 0.0
    result.sim_time = result.steps * dt_control
    result.wall_time = time.perf_counter() - start
    return result
