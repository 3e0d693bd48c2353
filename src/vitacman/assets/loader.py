"""`load_object(folder)`: a PartNet-Mobility (+ GAPartNet) folder -> ObjectModel.

The folder holds `mobility.urdf` with its meshes, `meta.json` (`model_cat`) and `semantics.txt`;
GAPartNet adds `mobility_annotation_gapartnet.urdf` (handles split off as links fixed to their
part), `semantics_gapartnet.txt` and `link_annotation_gapartnet.json`. With the GAPartNet files
the annotated URDF and its semantics are read and handles become holdable parts; without them
the model says `handles_annotated=False` and has no holdable parts.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from vitacman.assets.categories import category_from_model_cat
from vitacman.assets.errors import AssetError
from vitacman.assets.gapartnet import HANDLE_CLASSES, read_part_annotations, read_semantics
from vitacman.assets.kinematics import joint_axes, movable_ancestor, rigid_groups
from vitacman.assets.model import HoldablePart, MovablePart, ObjectModel
from vitacman.assets.urdf import MOVABLE_TYPES, Urdf, read_urdf

MOBILITY_URDF = "mobility.urdf"
GAPARTNET_URDF = "mobility_annotation_gapartnet.urdf"
GAPARTNET_LINKS = "link_annotation_gapartnet.json"
META = "meta.json"
SEMANTICS = "semantics.txt"
#: meta.json "source" of the objects vitacman generates.
PROCEDURAL_SOURCE = "vitacman-procedural"
GAPARTNET_SEMANTICS = "semantics_gapartnet.txt"


def natural_key(name: str) -> list:
    """Sort key comparing digit runs as numbers: joint_2 < joint_10."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name)]


def read_model_cat(folder: Path) -> tuple[str, dict]:
    """(category, meta dict) from `meta.json`."""
    path = folder / META
    if not path.is_file():
        raise AssetError(path, "meta.json not found")
    try:
        meta = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise AssetError(path, f"malformed JSON ({err})") from None
    if not isinstance(meta, dict) or not isinstance(meta.get("model_cat"), str):
        raise AssetError(path, "no model_cat entry (a string)")
    return category_from_model_cat(meta["model_cat"], path), meta


def _movable_parts(urdf: Urdf, labels: dict[str, str]) -> tuple[MovablePart, ...]:
    movable = (j for j in urdf.joints if j.type in MOVABLE_TYPES)
    joints = sorted(movable, key=lambda j: natural_key(j.name))
    part_of_joint = {j.name: k for k, j in enumerate(joints, start=1)}
    axes, groups = joint_axes(urdf), rigid_groups(urdf)
    parts = []
    for k, joint in enumerate(joints, start=1):
        above = movable_ancestor(urdf, joint.parent)
        axis, origin = axes[joint.name]
        parts.append(
            MovablePart(
                part_id=k,
                joint_name=joint.name,
                joint_type=joint.type,
                links=tuple(groups[joint.name]),
                axis=axis,
                origin=origin,
                lower=joint.lower,
                upper=joint.upper,
                semantic=labels.get(joint.child, ""),
                parent_part=part_of_joint[above] if above else 0,
                continuous=joint.continuous,
            )
        )
    return tuple(parts)


def _holdable_parts(
    urdf: Urdf, handles: dict[str, str], part_of_joint: dict[str, int]
) -> tuple[HoldablePart, ...]:
    """Each handle link -> the movable part it opens: the nearest movable joint above it.

    A hinge handle (a lever on its own revolute joint) opens the part it is mounted on, so its
    own joint is skipped. A handle on the fixed body opens nothing and is not a holdable part.
    """
    above = urdf.parent_joint()
    holdables = []
    for link, category in handles.items():
        start = link
        if category == "hinge_handle" and above[link].type in MOVABLE_TYPES:
            start = above[link].parent
        joint = movable_ancestor(urdf, start)
        if joint is not None:
            holdables.append(HoldablePart((link,), part_of_joint[joint], category))
    return tuple(sorted(holdables, key=lambda h: (h.part_id, natural_key(h.links[0]))))


def load_object(folder: str | Path) -> ObjectModel:
    """Read a PartNet-Mobility folder; bad input raises AssetError naming the file."""
    folder = Path(folder).resolve()
    if not folder.is_dir():
        raise AssetError(folder, "object folder not found")
    category, meta = read_model_cat(folder)
    annotated = (folder / GAPARTNET_URDF).is_file()
    if not annotated and (folder / GAPARTNET_LINKS).is_file():
        raise AssetError(folder / GAPARTNET_LINKS, f"present without {GAPARTNET_URDF}")
    urdf_path = folder / (GAPARTNET_URDF if annotated else MOBILITY_URDF)
    urdf = read_urdf(urdf_path)
    links = {link.name for link in urdf.links}
    semantics = read_semantics(folder / (GAPARTNET_SEMANTICS if annotated else SEMANTICS), links)
    labels = {link: row.label for link, row in semantics.items()}
    handles = {}
    if annotated:
        if not (folder / GAPARTNET_LINKS).is_file():
            raise AssetError(folder / GAPARTNET_LINKS, f"not found, but {GAPARTNET_URDF} is")
        gaparts = read_part_annotations(folder / GAPARTNET_LINKS, links)
        labels.update({link: part.category for link, part in gaparts.items()})
        handles = {link: p.category for link, p in gaparts.items() if p.category in HANDLE_CLASSES}
    movable = _movable_parts(urdf, labels)
    part_of_joint = {p.joint_name: p.part_id for p in movable}
    return ObjectModel(
        object_id=folder.name,
        category=category,
        source="procedural" if meta.get("source") == PROCEDURAL_SOURCE else "partnet_mobility",
        urdf_path=str(urdf_path),
        root_link=urdf.root,
        movable_parts=movable,
        holdable_parts=_holdable_parts(urdf, handles, part_of_joint),
        handles_annotated=annotated,
    )
