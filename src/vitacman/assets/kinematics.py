"""Rest kinematics of a URDF tree: link poses and joint axes in the root (object) frame.

"Rest" means every joint at 0. The pose of a link is the product of its ancestors' joint
origins from the root, T_root_link = T_root_a @ ... @ T_parent_link, the URDF rotation of an
origin being R = Rz(yaw) Ry(pitch) Rx(roll) (fixed axes x, y, z). This is the pose SAPIEN gives
the link with the root at the identity and qpos = 0.
"""

from __future__ import annotations

import numpy as np

from vitacman.assets.urdf import MOVABLE_TYPES, Urdf
from vitacman.geometry import axis_angle_to_matrix, make_transform

_XYZ = np.eye(3)


def origin_transform(xyz, rpy) -> np.ndarray:
    """(4, 4) transform of a URDF origin (xyz metres, rpy radians)."""
    Rx, Ry, Rz = axis_angle_to_matrix(_XYZ, np.asarray(rpy, dtype=float))
    return make_transform(Rz @ Ry @ Rx, np.asarray(xyz, dtype=float))


def rest_link_poses(urdf: Urdf) -> dict[str, np.ndarray]:
    """link name -> (4, 4) T_root_link with every joint at 0."""
    poses = {urdf.root: np.eye(4)}
    below = urdf.child_joints()
    stack = [urdf.root]
    while stack:
        parent = stack.pop()
        for joint in below[parent]:
            poses[joint.child] = poses[parent] @ origin_transform(joint.xyz, joint.rpy)
            stack.append(joint.child)
    return poses


def joint_axes(urdf: Urdf) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """joint name -> (unit axis (3,), origin (3,)) in the root frame, for movable joints."""
    poses = rest_link_poses(urdf)
    axes = {}
    for joint in urdf.joints:
        if joint.type in MOVABLE_TYPES:
            T = poses[joint.child]
            axis = T[:3, :3] @ np.asarray(joint.axis, dtype=float)
            axes[joint.name] = (axis / np.linalg.norm(axis), T[:3, 3].copy())
    return axes


def rigid_groups(urdf: Urdf) -> dict[str, list[str]]:
    """Each movable joint's child link followed by the links fixed to it, in depth-first order.

    joint name -> link names. A link under a further movable joint starts that joint's group.
    """
    below = urdf.child_joints()
    groups = {}
    for joint in urdf.joints:
        if joint.type not in MOVABLE_TYPES:
            continue
        group, stack = [], [joint.child]
        while stack:
            name = stack.pop()
            group.append(name)
            stack.extend(j.child for j in reversed(below[name]) if j.type == "fixed")
        groups[joint.name] = group
    return groups


def movable_ancestor(urdf: Urdf, link: str) -> str | None:
    """The nearest movable joint at or above `link` (the one that moves it), or None."""
    above = urdf.parent_joint()
    while link in above:
        joint = above[link]
        if joint.type in MOVABLE_TYPES:
            return joint.name
        link = joint.parent
    return None
