"""The ground-truth handle grasp: a pinch on a handle from its collision geometry.

World frame = object frame (z up, front -x). Gripper (hand) frame as in
`vitacman.perception.gripper`: z = approach, y = closing axis, x = y cross z, origin midway
between the fingertips.

- The handle: of the part's handle links, the front-most (lowest mean x of its hull vertices).
- Approach a: into the face of the part's own link that the handle stands on (the outward
  normal of the nearest hull face at the handle centroid, negated).
- Closing axis y: across the handle, the in-plane (perpendicular to a) minor principal axis of
  the handle's hull vertices; x along its length.
- Grasp point g: the handle centroid moved along a onto the handle's front; fingertips at
  g + depth a with depth = min(approach_depth, room to the face - margin).
- Width: the handle's extent along y inside the fingers' box (a dense grid tested against the
  hulls) plus `clearance` on each side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vitacman.perception.gripper import GripperModel
from vitacman.sim.scene import ArticulatedScene
from vitacman.sim.tactile import ConvexSurface, link_surface


@dataclass(frozen=True)
class HandleGrasp:
    """T_world_hand (4, 4) or None, finger opening (m), the handle link, and why not ("")."""

    T_world_hand: np.ndarray | None
    width: float
    link: str
    reason: str


def _world(surface: ConvexSurface, T: np.ndarray) -> np.ndarray:
    return surface.vertices @ T[:3, :3].T + T[:3, 3]


def handle_grasp(scene: ArticulatedScene, part_id: int, gripper: GripperModel,
                 approach_depth: float = 0.015, margin: float = 0.003,
                 clearance: float = 0.004, grid: int = 41) -> HandleGrasp:
    """A pinch on part k's front-most handle at the scene's current joint state."""
    model = scene.model
    handles = [name for h in model.handles_of(part_id) for name in h.links]
    if not handles:
        return HandleGrasp(None, np.nan, "", f"part {part_id} of {model.object_id} has no "
                           "annotated handle")
    poses = scene.link_poses()
    surfaces = {name: link_surface(scene.links[name]) for name in handles}
    name = min(handles, key=lambda n: _world(surfaces[n], poses[n])[:, 0].mean())
    T_handle = poses[name]
    vertices = _world(surfaces[name], T_handle)
    centre = vertices.mean(0)

    part_link = model.part(part_id).link
    T_part = poses[part_link]
    panel = link_surface(scene.links[part_link])
    c_part = np.linalg.inv(T_part) @ np.r_[centre, 1.0]
    per_plane = panel.normals @ c_part[:3] - panel.offsets  # (hulls, faces)
    hull = int(per_plane.max(1).argmin())
    face = int(per_plane[hull].argmax())
    approach = -(T_part[:3, :3] @ panel.normals[hull, face])

    rel = vertices - centre
    in_plane = rel - np.outer(rel @ approach, approach)
    _, vecs = np.linalg.eigh(in_plane.T @ in_plane)
    length_axis = vecs[:, 2]
    closing = np.cross(approach, length_axis)
    closing /= np.linalg.norm(closing)
    R = np.c_[np.cross(closing, approach), closing, approach]

    front = float((vertices @ approach).min())
    g = centre + (front - centre @ approach) * approach
    room = float(per_plane[hull, face]) - (centre - g) @ (-approach)  # g to the face
    depth = min(approach_depth, room - margin)
    if depth < 0.002:
        return HandleGrasp(None, np.nan, name, f"handle {name} stands {room * 1e3:.1f} mm off "
                           "its face: no room for the fingertips")
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, g + depth * approach

    h, L, half = gripper.finger_height / 2, gripper.finger_length, gripper.max_opening / 2
    axes = np.meshgrid(np.linspace(-h, h, 9), np.linspace(-half, half, grid),
                       np.linspace(-L, 0.0, 11), indexing="ij")
    probe = np.stack([a.ravel() for a in axes], 1)
    T_link_hand = np.linalg.inv(T_handle) @ T
    inside = surfaces[name].signed_distance(probe @ T_link_hand[:3, :3].T
                                            + T_link_hand[:3, 3]) <= 0
    if not inside.any():
        return HandleGrasp(None, np.nan, name, f"handle {name} is not between the fingers")
    width = 2.0 * float(np.abs(probe[inside, 1]).max()) + 2.0 * clearance
    if width > gripper.max_opening:
        return HandleGrasp(None, np.nan, name, f"handle {name} too wide for the gripper: "
                           f"{width * 1e3:.1f} mm > {gripper.max_opening * 1e3:.1f} mm")
    return HandleGrasp(T, width, name, "")
