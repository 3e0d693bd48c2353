"""Helpers of the asset tests: the real object's location, object folders, SAPIEN loading."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

import vitacman.config
from vitacman.assets.procedural import build_object, object_seed
from vitacman.assets.procedural.writer import write_object

FIXTURE_ID = "45780"


def partnet_dir() -> Path:
    """Where the real PartNet-Mobility objects are: $VITACMAN_PARTNET_DIR or ../shared/..."""
    default = Path(vitacman.config.ROOT_DIR).parent / "shared/assets/partnet_mobility"
    return Path(os.environ.get("VITACMAN_PARTNET_DIR", default))


def copy_text_files(src: Path, dst: Path, skip=()) -> Path:
    """A copy of an object folder's text files in `dst`; the meshes are linked, not copied."""
    dst.mkdir(parents=True, exist_ok=True)
    for path in src.iterdir():
        if path.is_file() and path.name not in skip:
            shutil.copy(path, dst / path.name)
    (dst / "textured_objs").symlink_to(src / "textured_objs", target_is_directory=True)
    return dst


def make_object(ranges: dict, category: str, index: int, folder: Path, seed: int = 0):
    """(ObjectSpec, folder) of procedural object `index` of `category`, written to `folder`."""
    spec = build_object(
        category,
        folder.name,
        object_seed(seed, category, index),
        ranges[category],
        ranges["common"],
    )
    write_object(spec, folder, {"seed": seed, "index": index})
    return spec, folder


class SapienObject:
    """A URDF loaded in a physics-only SAPIEN scene (no render device: visuals are dropped)."""

    def __init__(self, urdf_path: Path) -> None:
        import sapien

        self.scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
        loader = self.scene.create_urdf_loader()
        loader.fix_root_link = True
        builder = loader.load_file_as_articulation_builder(str(urdf_path))
        for link in builder.link_builders:
            link.visual_records = []
        self.articulation = builder.build()
        self.joints = self.articulation.get_active_joints()
        self.set_qpos({})

    def set_qpos(self, values: dict[str, float]) -> None:
        """Joint name -> position; every other joint at 0."""
        qpos = np.array([values.get(j.name, 0.0) for j in self.joints], dtype=np.float32)
        self.articulation.set_qpos(qpos)

    def link_poses(self) -> dict[str, np.ndarray]:
        """link name -> (4, 4) T_root_link (the root is fixed at the world origin)."""
        return {
            link.name: link.entity_pose.to_transformation_matrix()
            for link in self.articulation.links
        }

    def limits(self) -> dict[str, tuple[float, float]]:
        return {j.name: tuple(float(v) for v in j.get_limits()[0]) for j in self.joints}

    def joint_axes(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """joint name -> (axis, point on it) in the root frame: the x axis of the joint frame."""
        poses = {j.name: j.get_global_pose().to_transformation_matrix() for j in self.joints}
        return {name: (T[:3, 0], T[:3, 3]) for name, T in poses.items()}


def obj_vertices(path: Path) -> np.ndarray:
    """(V, 3) vertices of an OBJ file."""
    rows = [line.split()[1:4] for line in path.read_text().splitlines() if line.startswith("v ")]
    return np.array(rows, dtype=float)


def open_amount(lower: float, upper: float) -> float:
    """The joint limit farther from 0 (the closed state): the fully open position."""
    return upper if abs(upper) >= abs(lower) else lower
