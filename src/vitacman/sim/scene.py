"""An ObjectModel in a SAPIEN scene: its articulation, lights, materials and link bookkeeping.

World frame = the object frame (the URDF root link sits at the origin, fixed). Joint positions
are given in movable-part order (k = 1..K).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vitacman.assets import ObjectModel
from vitacman.sim.vulkan import use_project_vulkan_driver

use_project_vulkan_driver()
import sapien  # noqa: E402  (after the Vulkan driver is chosen)


@dataclass(frozen=True)
class RenderSettings:
    """Shader ("default" rasterisation or "rt" ray tracing), samples per pixel for "rt",
    image size, vertical field of view (rad) and clipping planes (m)."""

    shader: str = "default"
    spp: int = 8
    denoiser: str = "none"
    width: int = 640
    height: int = 480
    fovy: float = np.deg2rad(58.0)
    near: float = 0.05
    far: float = 20.0

    def __post_init__(self) -> None:
        if self.shader not in ("default", "rt", "minimal"):
            raise ValueError(
                f"render shader must be 'default', 'minimal' or 'rt', got {self.shader!r}")
        if self.width < 8 or self.height < 8 or not 0 < self.fovy < np.pi:
            raise ValueError(f"bad image size or field of view: {self}")


def configure_renderer(settings: RenderSettings) -> None:
    """Select the camera shader (process-wide in SAPIEN; call before creating cameras)."""
    sapien.render.set_camera_shader_dir(settings.shader)
    if settings.shader == "rt":
        sapien.render.set_ray_tracing_samples_per_pixel(int(settings.spp))
        sapien.render.set_ray_tracing_denoiser(settings.denoiser)


_DEVICE_KEEPALIVE: list = []


def _keep_render_device() -> None:
    """Hold one render system for the life of the process.

    SAPIEN frees the Vulkan device with the last scene that uses it, and the next scene pays
    the whole start-up again (5-15 s on lavapipe): one object after another, every first
    frame would cost that much.
    """
    if not _DEVICE_KEEPALIVE:
        _DEVICE_KEEPALIVE.append(sapien.render.RenderSystem())


class ArticulatedScene:
    """One object in its own SAPIEN scene, with lookup tables from render ids to part ids."""

    def __init__(self, model: ObjectModel, settings: RenderSettings) -> None:
        _keep_render_device()
        self.model = model
        self.settings = settings
        self.scene = sapien.Scene()
        loader = self.scene.create_urdf_loader()
        loader.fix_root_link = True
        self.articulation = loader.load(model.urdf_path)
        if self.articulation is None:
            raise RuntimeError(f"SAPIEN could not load {model.urdf_path}")
        self.articulation.set_root_pose(sapien.Pose())
        self.links = {link.name: link for link in self.articulation.get_links()}
        joints = [j.name for j in self.articulation.get_active_joints()]
        self._qpos_index = []
        for part in model.movable_parts:
            if part.joint_name not in joints:
                raise RuntimeError(f"{model.object_id}: joint {part.joint_name} is not an active "
                                   f"joint of the loaded articulation ({joints})")
            self._qpos_index.append(joints.index(part.joint_name))
        self._n_dof = len(joints)

        # entity id -> movable id k / holdable id k (0 elsewhere)
        part_of_link = {name: p.part_id for p in model.movable_parts for name in p.links}
        handle_of_link = {name: h.part_id for h in model.holdable_parts for name in h.links}
        max_id = max(link.entity.per_scene_id for link in self.links.values()) + 1
        self.movable_lut = np.zeros(max_id + 1, dtype=np.int16)
        self.holdable_lut = np.zeros(max_id + 1, dtype=np.int16)
        self.link_of_id: dict[int, str] = {}
        for name, link in self.links.items():
            eid = link.entity.per_scene_id
            self.link_of_id[eid] = name
            self.movable_lut[eid] = part_of_link.get(name, 0)
            self.holdable_lut[eid] = handle_of_link.get(name, 0)
        missing = set(part_of_link) - set(self.links)
        if missing:
            raise RuntimeError(f"{model.object_id}: links {sorted(missing)} not in the URDF")
        self.camera = self.scene.add_camera("camera", settings.width, settings.height,
                                            settings.fovy, settings.near, settings.far)
        self._lights: list = []
        self.set_lighting(np.random.default_rng(0), ambient=(0.4, 0.4), intensity=(0.8, 0.8))

    # --- joint state -----------------------------------------------------------------------
    def set_qpos(self, qpos: np.ndarray) -> None:
        """Set joint positions (K,) in part order; other active joints stay at 0."""
        full = np.zeros(self._n_dof, dtype=np.float32)
        full[self._qpos_index] = np.asarray(qpos, dtype=np.float32)
        self.articulation.set_qpos(full)

    def bounds(self) -> np.ndarray:
        """(2, 3) axis-aligned bounds of the object's visual geometry in the world frame."""
        boxes = []
        for link in self.links.values():
            body = link.entity.find_component_by_type(sapien.render.RenderBodyComponent)
            if body is not None and body.render_shapes:
                boxes.append(body.compute_global_aabb_tight())
        if not boxes:
            raise RuntimeError(f"{self.model.object_id}: no visual geometry to render")
        boxes = np.asarray(boxes, dtype=np.float64)
        return np.stack([boxes[:, 0].min(0), boxes[:, 1].max(0)])

    def link_poses(self) -> dict[str, np.ndarray]:
        """Every link's 4x4 pose in the world (= object) frame at the current joint state."""
        return {name: link.entity_pose.to_transformation_matrix().astype(np.float64)
                for name, link in self.links.items()}

    # --- appearance ------------------------------------------------------------------------
    def set_lighting(self, rng: np.random.Generator, ambient: tuple[float, float],
                     intensity: tuple[float, float]) -> None:
        """Random ambient level and one or two directional lights from above the object."""
        for light in self._lights:
            self.scene.remove_light(light)
        self._lights = []
        self.scene.set_ambient_light([float(rng.uniform(*ambient))] * 3)
        for _ in range(int(rng.integers(1, 3))):
            direction = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), -rng.uniform(0.5, 1.5)])
            color = [float(rng.uniform(*intensity))] * 3
            self._lights.append(self.scene.add_directional_light(direction, color))

    def randomize_materials(self, rng: np.random.Generator) -> None:
        """Give untextured parts a random base colour and roughness (textures are kept)."""
        for link in self.links.values():
            body = link.entity.find_component_by_type(sapien.render.RenderBodyComponent)
            if body is None:
                continue
            color = [*rng.uniform(0.15, 0.95, size=3), 1.0]
            for shape in body.render_shapes:
                for part in shape.parts:
                    material = part.material
                    if material.base_color_texture is None:
                        material.base_color = color
                        material.roughness = float(rng.uniform(0.3, 0.9))

    # --- camera ----------------------------------------------------------------------------
    def render(self, T_world_cam: np.ndarray) -> dict[str, np.ndarray]:
        """Render from an OpenCV camera pose (4x4, camera -> world).

        Returns rgb (H, W, 3) uint8, depth (H, W) float32 (0 = nothing), points_cam
        (H, W, 3) float32 in the OpenCV camera frame, entity (H, W) int32 render ids,
        intrinsics (3, 3).
        """
        self.camera.entity.set_pose(sapien.Pose(T_world_cam @ CV_TO_SAPIEN))
        self.scene.update_render()
        self.camera.take_picture()
        rgb = np.clip(self.camera.get_picture("Color")[..., :3] * 255.0 + 0.5, 0, 255)
        position = self.camera.get_picture("Position")  # OpenGL camera frame, w < 1 on a hit
        hit = position[..., 3] < 1.0
        points = position[..., :3] * np.array([1.0, -1.0, -1.0], dtype=np.float32)
        points[~hit] = 0.0
        seg = self.camera.get_picture("Segmentation")[..., 1].astype(np.int32)
        seg[~hit] = 0
        # SAPIEN's principal point counts pixel corners; ours sits on pixel centres.
        intrinsics = self.camera.get_intrinsic_matrix().astype(np.float64)
        intrinsics[:2, 2] -= 0.5
        return {
            "rgb": rgb.astype(np.uint8),
            "depth": np.where(hit, points[..., 2], 0.0).astype(np.float32),
            "points_cam": points.astype(np.float32),
            "entity": seg,
            "intrinsics": intrinsics.astype(np.float32),
        }

    def part_images(self, entity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Movable-id and holdable-id images (H, W) int16 from a render-id image."""
        ids = np.clip(entity, 0, len(self.movable_lut) - 1)
        return self.movable_lut[ids], self.holdable_lut[ids]


# OpenCV camera axes (x right, y down, z forward) expressed in SAPIEN's camera frame
# (x forward, y left, z up): T_world_sapiencam = T_world_cvcam @ CV_TO_SAPIEN.
CV_TO_SAPIEN = np.array(
    [[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)
