"""The real GAPartNet-annotated PartNet-Mobility object 45780 (storage furniture, two doors)."""

from __future__ import annotations

import numpy as np
import pytest

from vitacman.assets import load_object
from vitacman.assets.kinematics import rest_link_poses
from vitacman.assets.urdf import read_urdf
from vitacman.geometry import joint_transform

from .helpers import SapienObject, copy_text_files

# From mobility_annotation_gapartnet.urdf: joint origins and axes in link_2's frame, and the
# fixed joint base -> link_2 with rpy (pi/2, 0, -pi/2), which maps (x, y, z) to (-z, -x, y).
UPPER = 1.6399113651738721
JOINT_0_XYZ = (-0.6849369945283518, -0.4971410036087036, 0.3456953636447484)
JOINT_1_XYZ = (0.6905009497323268, 0.6374779939651488, 0.3429282138190328)


def to_base(v):
    x, y, z = v
    return np.array([-z, -x, y])


@pytest.fixture(scope="module")
def model(fixture_folder):
    return load_object(fixture_folder)


def test_identity_category_and_urdf(model, fixture_folder):
    assert model.object_id == "45780"
    assert model.category == "storage_furniture"
    assert model.source == "partnet_mobility"
    assert model.urdf_path == str(fixture_folder / "mobility_annotation_gapartnet.urdf")
    assert model.root_link == "base"
    assert model.handles_annotated


def test_two_hinged_doors_in_the_object_frame(model):
    assert [p.joint_name for p in model.movable_parts] == ["joint_0", "joint_1"]
    door_0, door_1 = model.movable_parts
    assert (door_0.part_id, door_0.joint_type, door_0.links) == (
        1,
        "revolute",
        ("link_0", "link_3"),
    )
    assert (door_1.part_id, door_1.joint_type, door_1.links) == (
        2,
        "revolute",
        ("link_1", "link_4"),
    )
    np.testing.assert_allclose(door_0.axis, to_base((0, -1, 0)), atol=1e-12)
    np.testing.assert_allclose(door_0.axis, (0, 0, -1), atol=1e-12)
    np.testing.assert_allclose(door_1.axis, (0, 0, 1), atol=1e-12)
    np.testing.assert_allclose(door_0.origin, to_base(JOINT_0_XYZ), atol=1e-12)
    np.testing.assert_allclose(door_1.origin, to_base(JOINT_1_XYZ), atol=1e-12)
    for door in (door_0, door_1):
        assert (door.lower, door.upper) == (0.0, UPPER)
        assert door.semantic == "hinge_door" and door.parent_part == 0 and not door.continuous


def test_two_handles_each_on_its_own_door(model):
    assert [(h.links, h.part_id, h.semantic) for h in model.holdable_parts] == [
        (("link_3",), 1, "line_fixed_handle"),
        (("link_4",), 2, "line_fixed_handle"),
    ]
    assert model.handles_of(1) == (model.holdable_parts[0],)


def test_handles_sit_on_the_free_edge_of_their_door(model, fixture_folder):
    """Geometry, not names: each handle's box is in front of its door, far from the hinge."""
    import json

    boxes = {
        e["link_name"]: np.array(e["bbox"])
        for e in json.loads((fixture_folder / "link_annotation_gapartnet.json").read_text())
        if e["bbox"]
    }
    for door in model.movable_parts:
        (handle,) = model.handles_of(door.part_id)
        centre, door_box = boxes[handle.links[0]].mean(axis=0), boxes[door.link]
        assert centre[0] < door_box[:, 0].min()  # in front (-x) of the door
        hinge_distance = np.linalg.norm(np.cross(door.axis, centre - np.array(door.origin)))
        door_width = np.ptp(door_box[:, 1])
        assert hinge_distance > 0.8 * door_width


def test_without_any_annotation_there_are_no_holdable_parts(fixture_folder, tmp_path, model):
    """Neither GAPartNet's files nor PartNet's hierarchy: nothing marks the handles."""
    skip = {"mobility_annotation_gapartnet.urdf", "link_annotation_gapartnet.json",
            "semantics_gapartnet.txt", "mobility_v2.json", "result.json"}
    plain = load_object(copy_text_files(fixture_folder, tmp_path / "45780", skip=skip))
    assert plain.urdf_path.endswith("/mobility.urdf")
    assert not plain.handles_annotated and plain.holdable_parts == ()
    assert [p.links for p in plain.movable_parts] == [("link_0",), ("link_1",)]  # handles merged
    assert [p.semantic for p in plain.movable_parts] == ["hinge_door", "hinge_door"]
    for a, b in zip(plain.movable_parts, model.movable_parts, strict=True):
        np.testing.assert_allclose(a.axis, b.axis)
        np.testing.assert_allclose(a.origin, b.origin)


def test_rest_kinematics_match_sapien(fixture_folder, model):
    sim = SapienObject(fixture_folder / "mobility_annotation_gapartnet.urdf")
    ours = rest_link_poses(read_urdf(model.urdf_path))
    theirs = sim.link_poses()
    assert set(ours) == set(theirs)
    for name, T in ours.items():
        np.testing.assert_allclose(theirs[name], T, atol=1e-5, err_msg=name)
    axes = sim.joint_axes()
    for part in model.movable_parts:
        axis, point = axes[part.joint_name]
        np.testing.assert_allclose(axis, part.axis, atol=1e-5)
        np.testing.assert_allclose(point, part.origin, atol=1e-5)
    limits = sim.limits()
    assert sorted(limits) == ["joint_0", "joint_1"]
    for lower, upper in limits.values():
        assert (lower, upper) == pytest.approx((0.0, UPPER), abs=1e-6)


def test_opening_a_door_moves_that_door_and_its_handle_only(fixture_folder, model):
    sim = SapienObject(fixture_folder / "mobility_annotation_gapartnet.urdf")
    rest = sim.link_poses()
    for part in model.movable_parts:
        sim.set_qpos({part.joint_name: 1.0})
        opened = sim.link_poses()
        moved = {n for n in rest if not np.allclose(opened[n], rest[n], atol=1e-5)}
        assert moved == set(part.links)
        T = joint_transform(
            part.joint_type, np.array(part.axis), np.array(part.origin), np.array(1.0)
        )
        for name in part.links:
            np.testing.assert_allclose(opened[name], T @ rest[name], atol=1e-5)
