"""PartNet's own part hierarchy: handles and GAPartNet-style classes where GAPartNet is absent.

`mobility_v2.json` lists, for each URDF link `link_<id>`, the PartNet parts it holds
(`{"name": "handle", "id": 12}`); `result.json` is the part tree, each node's `objs` naming the
meshes (`textured_objs/<obj>.obj`) of that part and its children. A handle part's meshes are
visuals (and collisions) of its link in `mobility.urdf`. `split_off_handles` moves them into a
link of their own, fixed to the link they came from, as GAPartNet's annotated URDFs do, so the
renderer can segment the handle (holdable id h) and the rest of the platform reads it like a
GAPartNet handle.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from vitacman.assets.errors import AssetError
from vitacman.assets.urdf import Joint, Link, MeshRef, Urdf

HIERARCHY = "mobility_v2.json"
PART_TREE = "result.json"
#: PartNet's name of a handle part.
HANDLE_PART = "handle"
#: The class a handle derived from PartNet's hierarchy gets (GAPartNet would say line or round).
PARTNET_HANDLE = "handle"

#: (PartNet-Mobility label, URDF joint type) -> GAPartNet's movable class.
_CLASSES = {
    ("door", "revolute"): "hinge_door",
    ("rotation_door", "revolute"): "hinge_door",
    ("drawer", "prismatic"): "slider_drawer",
    ("lid", "revolute"): "hinge_lid",
    ("rotation_lid", "revolute"): "hinge_lid",
    ("cover_lid", "revolute"): "hinge_lid",
    ("lid", "prismatic"): "slider_lid",
}


def gapartnet_class(label: str, joint_type: str) -> str:
    """GAPartNet's class for a movable part from its PartNet-Mobility label and joint type
    (door, rotation_door -> hinge_door; drawer -> slider_drawer; lids -> hinge_lid or
    slider_lid); any other part (knobs, buttons, trays, shelves, sliding doors) keeps its label."""
    return _CLASSES.get((label, joint_type), label)


def has_hierarchy(folder: Path) -> bool:
    return (folder / HIERARCHY).is_file() and (folder / PART_TREE).is_file()


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise AssetError(path, f"malformed JSON ({err})") from None


def _meshes_of_parts(tree: list, path: Path) -> dict[int, set[str]]:
    """part id -> the mesh names (`original-26`) of that node and every node below it."""
    meshes: dict[int, set[str]] = {}

    def walk(node) -> set[str]:
        if not isinstance(node, dict):
            raise AssetError(path, f"a part node is not an object: {node!r}")
        found = set(node.get("objs") or ())
        for child in node.get("children") or ():
            found |= walk(child)
        if "id" in node:
            meshes[int(node["id"])] = found
        return found

    for root in tree if isinstance(tree, list) else [tree]:
        walk(root)
    return meshes


def read_handle_meshes(folder: Path) -> dict[str, dict[int, set[str]]]:
    """link name -> {handle part id -> its mesh names}, from the folder's hierarchy files."""
    links = _read_json(folder / HIERARCHY)
    if not isinstance(links, list):
        raise AssetError(folder / HIERARCHY, "expected a list of links")
    meshes = _meshes_of_parts(_read_json(folder / PART_TREE), folder / PART_TREE)
    handles: dict[str, dict[int, set[str]]] = {}
    for entry in links:
        if not isinstance(entry, dict) or "id" not in entry:
            raise AssetError(folder / HIERARCHY, f"a link entry has no id: {entry!r}")
        for part in entry.get("parts") or ():
            if part.get("name") == HANDLE_PART:
                pid = int(part["id"])
                if pid not in meshes:
                    raise AssetError(folder / PART_TREE, f"handle part {pid} is not in the tree")
                handles.setdefault(f"link_{entry['id']}", {})[pid] = meshes[pid]
    return handles


def _absolute(ref: MeshRef, mesh_root: Path) -> MeshRef:
    return replace(ref, filename=str(mesh_root / ref.filename.removeprefix("package://")))


def split_off_handles(urdf: Urdf, handle_meshes: dict[str, dict[int, set[str]]],
                      mesh_root: Path) -> tuple[Urdf, dict[str, str]]:
    """(a URDF whose handle meshes are links of their own, {handle link: the link it left}).

    Each handle part of a link becomes `<link>_handle_<part id>`, holding the visuals and
    collisions whose mesh file is one of the part's meshes, fixed to its link at the identity
    (the mesh origins are unchanged). Every mesh path becomes absolute (under `mesh_root`, the
    source folder), so the URDF can be written anywhere. Handle parts with no mesh in their
    link are left out.
    """
    links, handles, joints, owner = [], [], list(urdf.joints), {}
    for link in urdf.links:
        visuals = [_absolute(r, mesh_root) for r in link.visuals]
        collisions = [_absolute(r, mesh_root) for r in link.collisions]
        for pid, names in sorted(handle_meshes.get(link.name, {}).items()):
            mine = [r for r in visuals if Path(r.filename).stem in names]
            if not mine:
                continue
            touched = [r for r in collisions if Path(r.filename).stem in names]
            visuals = [r for r in visuals if r not in mine]
            collisions = [r for r in collisions if r not in touched]
            name = f"{link.name}_handle_{pid}"
            handles.append(Link(name, tuple(mine), tuple(touched)))
            joints.append(Joint(f"{name}_fixed", "fixed", link.name, name))
            owner[name] = link.name
        links.append(Link(link.name, tuple(visuals), tuple(collisions)))
    return Urdf(urdf.name, tuple(links + handles), tuple(joints)), owner
