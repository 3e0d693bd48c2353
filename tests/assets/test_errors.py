"""Bad object folders: each gives an AssetError naming the file and the problem."""

from __future__ import annotations

import json
import math
import re

import pytest

from vitacman.assets import AssetError, UnknownCategoryError, load_object

from .helpers import copy_text_files

GAPARTNET_URDF = "mobility_annotation_gapartnet.urdf"


@pytest.fixture
def folder(fixture_folder, tmp_path):
    """A writable copy of the fixture's text files (meshes linked)."""
    return copy_text_files(fixture_folder, tmp_path / "45780")


def edit(path, old, new, count=1):
    text = path.read_text()
    assert text.count(old) >= count, f"{old!r} not in {path.name}"
    path.write_text(text.replace(old, new, count))


def raises(folder, file_name, *patterns):
    with pytest.raises(AssetError) as err:
        load_object(folder)
    assert err.value.path == folder / file_name
    message = str(err.value)
    assert message.startswith(str(folder / file_name))
    for pattern in patterns:
        assert re.search(pattern, message), message
    return err.value


def test_missing_folder(tmp_path):
    with pytest.raises(AssetError, match="object folder not found"):
        load_object(tmp_path / "nothing")


def test_missing_urdf(folder):
    for name in (GAPARTNET_URDF, "link_annotation_gapartnet.json", "mobility.urdf"):
        (folder / name).unlink()
    raises(folder, "mobility.urdf", "URDF file not found")


def test_malformed_urdf(folder):
    (folder / GAPARTNET_URDF).write_text('<?xml version="1.0" ?>\n<robot name="x">\n\t<link name=')
    raises(folder, GAPARTNET_URDF, "malformed URDF", "XML error")


def test_urdf_without_robot_element(folder):
    (folder / GAPARTNET_URDF).write_text("<sdf><model/></sdf>")
    raises(folder, GAPARTNET_URDF, "malformed URDF", "<sdf>")


def test_missing_mesh_files(fixture_folder, tmp_path):
    folder = copy_text_files(fixture_folder, tmp_path / "45780")
    (folder / "textured_objs").unlink()
    (folder / "textured_objs").mkdir()
    for mesh in (fixture_folder / "textured_objs").iterdir():
        if mesh.name not in ("original-48.obj", "original-61.obj"):
            (folder / "textured_objs" / mesh.name).symlink_to(mesh)
    raises(
        folder, GAPARTNET_URDF, r"2 mesh file\(s\) not found", "original-48.obj", "original-61.obj"
    )


def test_joint_referencing_an_unknown_link(folder):
    edit(folder / GAPARTNET_URDF, '<child link="link_3"/>', '<child link="link_9"/>')
    raises(folder, GAPARTNET_URDF, "joint 'joint_3' references unknown child link 'link_9'")


def test_unknown_category(folder):
    meta = json.loads((folder / "meta.json").read_text())
    (folder / "meta.json").write_text(json.dumps({**meta, "model_cat": "Chair"}))
    err = raises(folder, "meta.json", "unknown model_cat 'Chair'", "StorageFurniture", "TrashCan")
    assert isinstance(err, UnknownCategoryError)
    extra = load_object(folder, extra_categories=True)
    assert (extra.category, extra.extra) == ("chair", True)
    (folder / "meta.json").write_text(json.dumps({**meta, "model_cat": "KitchenPot"}))
    assert load_object(folder, extra_categories=True).category == "kitchen_pot"


def test_missing_or_malformed_meta(folder):
    (folder / "meta.json").write_text("{not json")
    raises(folder, "meta.json", "malformed JSON")
    (folder / "meta.json").write_text(json.dumps({"anno_id": "45780"}))
    raises(folder, "meta.json", "no model_cat")
    (folder / "meta.json").unlink()
    raises(folder, "meta.json", "not found")


def test_continuous_joint_is_revolute_on_minus_pi_pi(folder):
    urdf = folder / GAPARTNET_URDF
    edit(urdf, '<joint name="joint_0" type="revolute">', '<joint name="joint_0" type="continuous">')
    edit(urdf, '<limit lower="0.0" upper="1.6399113651738721"/>', "")
    with pytest.warns(
        UserWarning, match=r"^45780: continuous joint\(s\) 'joint_0' treated as revolute on "
                           r"\[-pi, pi\]$"
    ):
        model = load_object(folder)
    assert model.notes == ("continuous joint(s) 'joint_0' treated as revolute on [-pi, pi]",)
    part = model.part(1)
    assert (part.joint_type, part.lower, part.upper, part.continuous) == (
        "revolute",
        -math.pi,
        math.pi,
        True,
    )
    assert not model.part(2).continuous


def test_revolute_joint_without_limits(folder):
    edit(folder / GAPARTNET_URDF, '<limit lower="0.0" upper="1.6399113651738721"/>', "")
    raises(folder, GAPARTNET_URDF, r"revolute joint 'joint_0' has no <limit")


def test_empty_joint_range(folder):
    edit(
        folder / GAPARTNET_URDF, 'lower="0.0" upper="1.6399113651738721"', 'lower="1.0" upper="1.0"'
    )
    raises(folder, GAPARTNET_URDF, r"joint 'joint_0' has an empty range \[1.0, 1.0\]")


def test_gapartnet_annotation_of_an_unknown_link(folder):
    path = folder / "link_annotation_gapartnet.json"
    entries = json.loads(path.read_text())
    entries[3]["link_name"] = "link_7"
    path.write_text(json.dumps(entries))
    raises(folder, "link_annotation_gapartnet.json", "link 'link_7' is not in the URDF")


def test_gapartnet_class_unknown(folder):
    path = folder / "link_annotation_gapartnet.json"
    entries = json.loads(path.read_text())
    entries[3]["category"] = "doorknob"
    path.write_text(json.dumps(entries))
    raises(folder, "link_annotation_gapartnet.json", "unknown GAPartNet class 'doorknob'")


def test_gapartnet_links_without_the_gapartnet_urdf(folder):
    (folder / GAPARTNET_URDF).unlink()
    raises(folder, "link_annotation_gapartnet.json", f"present without {GAPARTNET_URDF}")


def test_malformed_semantics(folder):
    (folder / "semantics_gapartnet.txt").write_text("link_0 hinge door\nlink_1 hinge\n")
    raises(folder, "semantics_gapartnet.txt", "line 2: expected")
    (folder / "semantics_gapartnet.txt").write_text("link_0 hinge door\nlink_8 fixed handle\n")
    raises(folder, "semantics_gapartnet.txt", "line 2: link 'link_8' is not in the URDF")
