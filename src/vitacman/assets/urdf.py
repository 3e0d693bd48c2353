"""URDF files <-> `Urdf` (links, joints, mesh references), with validation on reading.

Only what the platform uses is kept: mesh visuals and collisions (primitive geometries need no
file and are not recorded), joint origins (xyz, rpy), axes and limits. A joint's origin is the
pose of its child link frame in its parent link frame; its axis is in the child (joint) frame.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from vitacman.assets.errors import AssetError
from vitacman.assets.numbers import format_number

MOVABLE_TYPES = ("revolute", "prismatic")
_URDF_TYPES = ("revolute", "prismatic", "continuous", "fixed", "floating", "planar")
Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class MeshRef:
    """A mesh visual or collision: its file (relative to the URDF) and pose in the link frame."""

    filename: str
    xyz: Vec3 = (0.0, 0.0, 0.0)
    rpy: Vec3 = (0.0, 0.0, 0.0)
    name: str = ""


@dataclass(frozen=True)
class Link:
    name: str
    visuals: tuple[MeshRef, ...] = ()
    collisions: tuple[MeshRef, ...] = ()


@dataclass(frozen=True)
class Joint:
    """A URDF joint. Continuous joints are read as revolute on [-pi, pi] with `continuous`."""

    name: str
    type: str
    parent: str
    child: str
    xyz: Vec3 = (0.0, 0.0, 0.0)
    rpy: Vec3 = (0.0, 0.0, 0.0)
    axis: Vec3 = (1.0, 0.0, 0.0)
    lower: float = 0.0
    upper: float = 0.0
    continuous: bool = False


@dataclass(frozen=True)
class Urdf:
    """A robot description: links and joints in file order, and the file it came from."""

    name: str
    links: tuple[Link, ...]
    joints: tuple[Joint, ...]
    path: Path | None = field(default=None, compare=False)

    @property
    def root(self) -> str:
        """The one link that is no joint's child."""
        children = {j.child for j in self.joints}
        return next(link.name for link in self.links if link.name not in children)

    def link(self, name: str) -> Link:
        return next(link for link in self.links if link.name == name)

    def parent_joint(self) -> dict[str, Joint]:
        """child link name -> the joint above it."""
        return {j.child: j for j in self.joints}

    def child_joints(self) -> dict[str, list[Joint]]:
        """link name -> the joints below it, in file order."""
        below: dict[str, list[Joint]] = {link.name: [] for link in self.links}
        for j in self.joints:
            below[j.parent].append(j)
        return below


# ----------------------------------------------------------------------------------- reading


def _floats(text: str | None, n: int, default: Vec3, path: Path, what: str) -> tuple:
    if text is None:
        return default
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError:
        raise AssetError(path, f"{what}: {text!r} is not {n} numbers") from None
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise AssetError(path, f"{what}: {text!r} is not {n} finite numbers")
    return values


def _origin(element: ET.Element, path: Path, what: str) -> tuple[Vec3, Vec3]:
    origin = element.find("origin")
    if origin is None:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    zero = (0.0, 0.0, 0.0)
    return (
        _floats(origin.get("xyz"), 3, zero, path, f"{what} origin xyz"),
        _floats(origin.get("rpy"), 3, zero, path, f"{what} origin rpy"),
    )


def _meshes(link: ET.Element, tag: str, path: Path) -> tuple[MeshRef, ...]:
    refs = []
    for element in link.findall(tag):
        mesh = element.find("geometry/mesh")
        if mesh is None:
            continue
        filename = mesh.get("filename")
        if not filename:
            raise AssetError(path, f"link {link.get('name')!r}: a {tag} mesh has no filename")
        xyz, rpy = _origin(element, path, f"link {link.get('name')!r} {tag}")
        refs.append(MeshRef(filename, xyz, rpy, element.get("name", "")))
    return tuple(refs)


def _limits(element: ET.Element, name: str, jtype: str, path: Path) -> tuple[float, float]:
    if jtype == "continuous":
        return -math.pi, math.pi
    if jtype not in MOVABLE_TYPES:
        return 0.0, 0.0
    limit = element.find("limit")
    if limit is None or limit.get("lower") is None or limit.get("upper") is None:
        raise AssetError(path, f"{jtype} joint {name!r} has no <limit lower=... upper=...>")
    (lower,) = _floats(limit.get("lower"), 1, (0.0,), path, f"joint {name!r} lower limit")
    (upper,) = _floats(limit.get("upper"), 1, (0.0,), path, f"joint {name!r} upper limit")
    if not lower < upper:
        raise AssetError(path, f"joint {name!r} has an empty range [{lower}, {upper}]")
    return lower, upper


def _joint(element: ET.Element, links: set[str], path: Path) -> Joint:
    name, jtype = element.get("name"), element.get("type")
    if not name or not jtype:
        raise AssetError(path, "a <joint> lacks its name or type attribute")
    if jtype not in _URDF_TYPES:
        raise AssetError(path, f"joint {name!r} has unknown type {jtype!r}")
    if jtype in ("floating", "planar"):
        raise AssetError(path, f"joint {name!r}: {jtype} joints are not supported")
    ends = {}
    for end in ("parent", "child"):
        tag = element.find(end)
        ends[end] = tag.get("link") if tag is not None else None
        if not ends[end]:
            raise AssetError(path, f"joint {name!r} has no <{end} link=...>")
        if ends[end] not in links:
            raise AssetError(path, f"joint {name!r} references unknown {end} link {ends[end]!r}")
    xyz, rpy = _origin(element, path, f"joint {name!r}")
    axis_tag = element.find("axis")
    axis = _floats(
        axis_tag.get("xyz") if axis_tag is not None else None,
        3,
        (1.0, 0.0, 0.0),
        path,
        f"joint {name!r} axis",
    )
    norm = math.sqrt(sum(a * a for a in axis))
    if jtype != "fixed" and norm < 1e-9:
        raise AssetError(path, f"joint {name!r} has a zero axis")
    lower, upper = _limits(element, name, jtype, path)
    return Joint(
        name=name,
        type="revolute" if jtype == "continuous" else jtype,
        parent=ends["parent"],
        child=ends["child"],
        xyz=xyz,
        rpy=rpy,
        axis=tuple(a / norm for a in axis) if norm >= 1e-9 else axis,
        lower=lower,
        upper=upper,
        continuous=jtype == "continuous",
    )


def _check_tree(urdf: Urdf, path: Path) -> None:
    """One root, every other link with exactly one parent joint, no cycle."""
    seen: dict[str, str] = {}
    for j in urdf.joints:
        if j.child in seen:
            raise AssetError(
                path, f"link {j.child!r} is the child of two joints ({seen[j.child]!r}, {j.name!r})"
            )
        seen[j.child] = j.name
    roots = [link.name for link in urdf.links if link.name not in seen]
    if len(roots) != 1:
        raise AssetError(path, f"the links must form one tree; found roots {roots}")
    below = urdf.child_joints()
    reached, stack = set(), [roots[0]]
    while stack:
        name = stack.pop()
        reached.add(name)
        stack.extend(j.child for j in below[name])
    unreached = [link.name for link in urdf.links if link.name not in reached]
    if unreached:
        raise AssetError(path, f"links {unreached} are not connected to the root (a cycle)")


def read_urdf(path: str | Path, check_meshes: bool = True) -> Urdf:
    """Parse and validate a URDF file; with `check_meshes`, every mesh file must exist."""
    path = Path(path)
    if not path.is_file():
        raise AssetError(path, "URDF file not found")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as err:
        raise AssetError(path, f"malformed URDF (XML error: {err})") from None
    if root.tag != "robot":
        raise AssetError(path, f"malformed URDF: the root element is <{root.tag}>, not <robot>")
    links = []
    for element in root.findall("link"):
        name = element.get("name")
        if not name:
            raise AssetError(path, "a <link> has no name")
        links.append(
            Link(name, _meshes(element, "visual", path), _meshes(element, "collision", path))
        )
    names = [link.name for link in links]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise AssetError(path, f"duplicate link names {duplicates}")
    if not links:
        raise AssetError(path, "malformed URDF: no <link>")
    joints = tuple(_joint(e, set(names), path) for e in root.findall("joint"))
    urdf = Urdf(root.get("name", ""), tuple(links), joints, path)
    _check_tree(urdf, path)
    if check_meshes:
        missing = sorted(
            {
                ref.filename
                for link in links
                for ref in (*link.visuals, *link.collisions)
                if not (path.parent / ref.filename.removeprefix("package://")).is_file()
            }
        )
        if missing:
            shown = ", ".join(missing[:5]) + (
                f" and {len(missing) - 5} more" if len(missing) > 5 else ""
            )
            raise AssetError(path, f"{len(missing)} mesh file(s) not found: {shown}")
    return urdf


# ----------------------------------------------------------------------------------- writing


def _xyz(values) -> str:
    return " ".join(format_number(v) for v in values)


def _add_origin(parent: ET.Element, xyz: Vec3, rpy: Vec3) -> None:
    ET.SubElement(parent, "origin", xyz=_xyz(xyz), rpy=_xyz(rpy))


def urdf_to_string(urdf: Urdf) -> str:
    """The URDF text: links then joints in the model's order, fixed-precision numbers."""
    robot = ET.Element("robot", name=urdf.name)
    for link in urdf.links:
        element = ET.SubElement(robot, "link", name=link.name)
        for tag, refs in (("visual", link.visuals), ("collision", link.collisions)):
            for ref in refs:
                shape = (
                    ET.SubElement(element, tag, name=ref.name)
                    if ref.name
                    else ET.SubElement(element, tag)
                )
                _add_origin(shape, ref.xyz, ref.rpy)
                ET.SubElement(ET.SubElement(shape, "geometry"), "mesh", filename=ref.filename)
    for j in urdf.joints:
        element = ET.SubElement(robot, "joint", name=j.name,
                                type="continuous" if j.continuous else j.type)
        _add_origin(element, j.xyz, j.rpy)
        if j.type != "fixed":
            ET.SubElement(element, "axis", xyz=_xyz(j.axis))
        ET.SubElement(element, "parent", link=j.parent)
        ET.SubElement(element, "child", link=j.child)
        if j.type in MOVABLE_TYPES and not j.continuous:
            ET.SubElement(
                element, "limit", lower=format_number(j.lower), upper=format_number(j.upper)
            )
    ET.indent(robot, space="  ")
    return '<?xml version="1.0" ?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def write_urdf(urdf: Urdf, path: str | Path) -> None:
    Path(path).write_text(urdf_to_string(urdf))
