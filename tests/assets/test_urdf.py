"""URDF reading (validation) and writing, on small hand-written files."""

from __future__ import annotations

import math

import pytest

from vitacman.assets import AssetError
from vitacman.assets.urdf import Joint, Link, MeshRef, Urdf, read_urdf, urdf_to_string, write_urdf


def urdf_file(tmp_path, body: str):
    path = tmp_path / "robot.urdf"
    path.write_text(f'<?xml version="1.0" ?>\n<robot name="r">\n{body}\n</robot>\n')
    return path


TWO_LINKS = '<link name="a"/><link name="b"/>'


def joint(jtype="revolute", parent="a", child="b", extra='<limit lower="0" upper="1"/>', name="j"):
    ends = f'<parent link="{parent}"/><child link="{child}"/>'
    return f'<joint name="{name}" type="{jtype}">{ends}{extra}</joint>'


def test_defaults_and_normalised_axis(tmp_path):
    urdf = read_urdf(
        urdf_file(
            tmp_path, TWO_LINKS + joint(extra='<axis xyz="0 0 2"/><limit lower="-1" upper="0.5"/>')
        )
    )
    (j,) = urdf.joints
    assert (j.xyz, j.rpy, j.axis, j.lower, j.upper) == ((0, 0, 0), (0, 0, 0), (0, 0, 1), -1.0, 0.5)
    urdf = read_urdf(urdf_file(tmp_path, TWO_LINKS + joint()))
    assert urdf.joints[0].axis == (1.0, 0.0, 0.0)  # the URDF default
    assert urdf.root == "a"


@pytest.mark.parametrize(
    "body, message",
    [
        (TWO_LINKS + joint(child="c"), "joint 'j' references unknown child link 'c'"),
        (TWO_LINKS + joint(parent="z"), "joint 'j' references unknown parent link 'z'"),
        (TWO_LINKS + joint(jtype="floating"), "floating joints are not supported"),
        (TWO_LINKS + joint(jtype="ball"), "unknown type 'ball'"),
        (TWO_LINKS + joint(extra='<axis xyz="0 0 0"/><limit lower="0" upper="1"/>'), "zero axis"),
        (
            TWO_LINKS + joint(extra='<axis xyz="0 1"/><limit lower="0" upper="1"/>'),
            "axis: '0 1' is not 3",
        ),
        (TWO_LINKS + joint(jtype="prismatic", extra=""), "prismatic joint 'j' has no <limit"),
        (TWO_LINKS + joint(extra='<limit lower="0" upper="nan"/>'), "upper limit"),
        (TWO_LINKS, r"one tree; found roots \['a', 'b'\]"),
        ('<link name="a"/><link name="a"/>', r"duplicate link names \['a'\]"),
        (
            '<link name="a"/><link name="b"/><link name="c"/>'
            + joint()
            + joint(parent="c", name="k"),
            "child of two joints",
        ),
        ("", "no <link>"),
    ],
)
def test_invalid_urdfs(tmp_path, body, message):
    with pytest.raises(AssetError, match=message) as err:
        read_urdf(urdf_file(tmp_path, body))
    assert err.value.path == tmp_path / "robot.urdf"


def test_cycle_detached_from_the_root(tmp_path):
    body = (
        '<link name="a"/><link name="b"/><link name="c"/><link name="d"/>'
        + joint(child="b")
        + joint(parent="c", child="d", name="k")
        + joint(parent="d", child="c", name="m")
    )
    with pytest.raises(AssetError, match=r"links \['c', 'd'\] are not connected to the root"):
        read_urdf(urdf_file(tmp_path, body))


def test_continuous_joint_reads_as_revolute_and_writes_back_continuous(tmp_path):
    urdf = read_urdf(urdf_file(tmp_path, TWO_LINKS + joint(jtype="continuous", extra="")))
    (j,) = urdf.joints
    assert (j.type, j.lower, j.upper, j.continuous) == ("revolute", -math.pi, math.pi, True)
    text = urdf_to_string(urdf)
    assert 'type="continuous"' in text and "<limit" not in text
    (tmp_path / "again.urdf").write_text(text)
    assert read_urdf(tmp_path / "again.urdf").joints == urdf.joints


def test_primitive_geometry_needs_no_file_and_meshes_are_checked(tmp_path):
    box = '<link name="a"><collision><geometry><box size="1 1 1"/></geometry></collision></link>'
    assert read_urdf(urdf_file(tmp_path, box)).links[0].collisions == ()
    mesh = '<link name="a"><visual><geometry><mesh filename="m/x.obj"/></geometry></visual></link>'
    with pytest.raises(AssetError, match=r"1 mesh file\(s\) not found: m/x.obj"):
        read_urdf(urdf_file(tmp_path, mesh))
    (tmp_path / "m").mkdir()
    (tmp_path / "m/x.obj").write_text("v 0 0 0\n")
    assert read_urdf(urdf_file(tmp_path, mesh)).links[0].visuals == (MeshRef("m/x.obj"),)


def test_write_then_read_gives_the_same_model(tmp_path):
    (tmp_path / "m.obj").write_text("v 0 0 0\n")
    mesh = MeshRef("m.obj", (0.1, -0.2, 0.3), (0.0, 0.5, -1.25), "door-1")
    urdf = Urdf(
        "r",
        (Link("base"), Link("a", (mesh,), (mesh,)), Link("b", (), (mesh,))),
        (
            Joint("j0", "fixed", "base", "a", (1.0, 2.0, 3.0), (0.1, 0.2, 0.3)),
            Joint(
                "j1",
                "prismatic",
                "a",
                "b",
                (0.0, 0.0, 0.5),
                (0.0, 0.0, 0.0),
                (0.0, -1.0, 0.0),
                -0.25,
                0.0,
            ),
        ),
    )
    path = tmp_path / "out.urdf"
    write_urdf(urdf, path)
    back = read_urdf(path)
    assert back == urdf
    assert urdf_to_string(back) == path.read_text()  # stable text
    assert "-0" not in urdf_to_string(
        Urdf("r", (Link("a", (MeshRef("m.obj", (-1e-9, 0, 0)),)),), ())
    )
