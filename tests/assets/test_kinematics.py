"""Rest kinematics (link poses, joint axes in the root frame) against SAPIEN's own."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vitacman.assets.kinematics import (
    joint_axes,
    movable_ancestor,
    origin_transform,
    rest_link_poses,
    rigid_groups,
)
from vitacman.assets.urdf import read_urdf
from vitacman.geometry import joint_transform

from .helpers import SapienObject

BOX = '<collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision>'

# a tree: base -fixed-> a -revolute-> b -prismatic-> c -fixed-> d, and a -revolute-> e
TREE = [
    ("f0", "fixed", "base", "a"),
    ("r1", "revolute", "a", "b"),
    ("p2", "prismatic", "b", "c"),
    ("f3", "fixed", "c", "d"),
    ("r4", "revolute", "a", "e"),
]


@pytest.fixture
def random_tree(tmp_path, rng):
    """A URDF with random joint origins (xyz, rpy) and axes, and its parameters."""
    links = "".join(f'<link name="{n}">{BOX}</link>' for n in ("base", "a", "b", "c", "d", "e"))
    joints, params = [], {}
    for name, jtype, parent, child in TREE:
        xyz, rpy, axis = rng.uniform(-1, 1, 3), rng.uniform(-np.pi, np.pi, 3), rng.normal(size=3)
        params[name] = (xyz, rpy, axis / np.linalg.norm(axis))
        xyz_, rpy_, axis_ = (" ".join(map(str, v.tolist())) for v in (xyz, rpy, axis))
        joints.append(
            f'<joint name="{name}" type="{jtype}"><origin xyz="{xyz_}" rpy="{rpy_}"/>'
            f'<axis xyz="{axis_}"/><parent link="{parent}"/><child link="{child}"/>'
            '<limit lower="-1" upper="1"/></joint>'
        )
    path = tmp_path / "tree.urdf"
    path.write_text(f'<robot name="tree">{links}{"".join(joints)}</robot>')
    return path, params


def test_origin_transform_is_urdf_fixed_axis_rpy(rng):
    xyz, rpy = rng.uniform(-1, 1, 3), rng.uniform(-np.pi, np.pi, 3)
    T = origin_transform(xyz, rpy)
    np.testing.assert_allclose(T[:3, :3], Rotation.from_euler("xyz", rpy).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], xyz)


def test_rest_poses_compose_the_chain(random_tree):
    path, params = random_tree
    poses = rest_link_poses(read_urdf(path))
    by_hand = {"base": np.eye(4)}
    for name, _, parent, child in TREE:
        xyz, rpy, _ = params[name]
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = Rotation.from_euler("xyz", rpy).as_matrix(), xyz
        by_hand[child] = by_hand[parent] @ T
    for link, T in by_hand.items():
        np.testing.assert_allclose(poses[link], T, atol=1e-12)


def test_links_and_axes_match_sapien(random_tree):
    path, _ = random_tree
    urdf = read_urdf(path)
    sim = SapienObject(path)
    poses, theirs = rest_link_poses(urdf), sim.link_poses()
    for link, T in poses.items():
        np.testing.assert_allclose(theirs[link], T, atol=1e-5, err_msg=link)
    ours_axes, sapien_axes = joint_axes(urdf), sim.joint_axes()
    assert sorted(ours_axes) == ["p2", "r1", "r4"]
    for name, (axis, origin) in ours_axes.items():
        np.testing.assert_allclose(sapien_axes[name][0], axis, atol=1e-5)
        np.testing.assert_allclose(sapien_axes[name][1], origin, atol=1e-5)


def test_moving_one_joint_is_joint_transform_about_the_object_frame_axis(random_tree):
    path, _ = random_tree
    urdf = read_urdf(path)
    sim = SapienObject(path)
    rest = sim.link_poses()
    below = {"r1": ["b", "c", "d"], "p2": ["c", "d"], "r4": ["e"]}
    for name, (axis, origin) in joint_axes(urdf).items():
        jtype = next(j.type for j in urdf.joints if j.name == name)
        sim.set_qpos({name: 0.7})
        moved = sim.link_poses()
        T = joint_transform(jtype, axis, origin, np.array(0.7))
        for link in rest:
            expected = T @ rest[link] if link in below[name] else rest[link]
            np.testing.assert_allclose(moved[link], expected, atol=1e-5, err_msg=f"{name} {link}")


def test_rigid_groups_and_movable_ancestors(random_tree):
    urdf = read_urdf(random_tree[0])
    assert rigid_groups(urdf) == {"r1": ["b"], "p2": ["c", "d"], "r4": ["e"]}
    assert [movable_ancestor(urdf, n) for n in ("base", "a", "b", "c", "d", "e")] == [
        None,
        None,
        "r1",
        "p2",
        "p2",
        "r4",
    ]
