"""`load_object(folder)`: a PartNet-Mobility (+ GAPartNet) folder -> ObjectModel.

The folder holds `mobility.urdf` with its meshes, `meta.json` (`model_cat`) and `semantics.txt`;
GAPartNet adds `mobility_annotation_gapartnet.urdf` (handles split off as links fixed to their
part), `semantics_gapartnet.txt` and `link_annotation_gapartnet.json`. With the GAPartNet files
the annotated URDF and its semantics are read and handles become holdable parts. Without them,
PartNet's own part hierarchy (`mobility_v2.json`, `result.json`) names the handles: their
meshes are split off into links of a derived URDF written under `derived_dir`, and the movable
parts get GAPartNet-style classes from their PartNet-Mobility labels
(`vitacman.assets.hierarchy`). Without either, the model says `handles_annotated=False` and has
no holdable parts.

What the loader changes or ignores is one line per object (`ObjectModel.notes`, and one
UserWarning): joints the source froze to `fixed` while semantics.txt still calls the link a hinge
or slider (the link is static), semantics rows naming links the URDF lacks (left out), and
continuous joints (revolute on [-pi, pi]).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import warnings
from dataclasses import replace
from pathlib import Path

from vitacman.assets.categories import category_from_model_cat, extra_category
from vitacman.assets.errors import AssetError, UnknownCategoryError
from vitacman.assets.gapartnet import (
    HANDLE_CLASSES,
    Semantic,
    read_part_annotations,
    read_semantics,
)
from vitacman.assets.hierarchy import (
    PARTNET_HANDLE,
    gapartnet_class,
    has_hierarchy,
    read_handle_meshes,
    split_off_handles,
)
from vitacman.assets.kinematics import joint_axes, movable_ancestor, rigid_groups
from vitacman.assets.model import HoldablePart, MovablePart, ObjectModel
from vitacman.assets.urdf import MOVABLE_TYPES, Urdf, read_urdf, urdf_to_string

MOBILITY_URDF = "mobility.urdf"
GAPARTNET_URDF = "mobility_annotation_gapartnet.urdf"
GAPARTNET_LINKS = "link_annotation_gapartnet.json"
META = "meta.json"
SEMANTICS = "semantics.txt"
#: meta.json "source" of the objects vitacman generates.
PROCEDURAL_SOURCE = "vitacman-procedural"
GAPARTNET_SEMANTICS = "semantics_gapartnet.txt"
#: The URDF with PartNet's handles split off, in `<derived_dir>/<object id>/`.
DERIVED_URDF = "mobility_handles.urdf"
#: semantics.txt joint kinds of a part that should move.
_MOVING_KINDS = ("hinge", "slider")


def natural_key(name: str) -> list:
    """Sort key comparing digit runs as numbers: joint_2 < joint_10."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name)]


def read_model_cat(folder: Path, extra: bool = False) -> tuple[str, dict, bool]:
    """(category, meta dict, whether it is an extra category) from `meta.json`; a `model_cat`
    outside the paper's eight raises UnknownCategoryError, or with `extra` is an extra
    category (`KitchenPot` -> `kitchen_pot`)."""
    path = folder / META
    if not path.is_file():
        raise AssetError(path, "meta.json not found")
    try:
        meta = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise AssetError(path, f"malformed JSON ({err})") from None
    if not isinstance(meta, dict) or not isinstance(meta.get("model_cat"), str):
        raise AssetError(path, "no model_cat entry (a string)")
    try:
        return category_from_model_cat(meta["model_cat"], path), meta, False
    except UnknownCategoryError:
        if not extra:
            raise
        return extra_category(meta["model_cat"]), meta, True


def _movable_parts(urdf: Urdf, labels: dict[str, str],
                   classify: bool = False) -> tuple[MovablePart, ...]:
    """The movable parts in joint-name order; with `classify`, PartNet-Mobility labels become
    GAPartNet classes (`gapartnet_class`)."""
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
                semantic=(gapartnet_class(labels.get(joint.child, ""), joint.type) if classify
                          else labels.get(joint.child, "")),
                parent_part=part_of_joint[above] if above else 0,
                continuous=joint.continuous,
            )
        )
    return tuple(parts)


def _levers(parts: tuple[MovablePart, ...]) -> tuple[tuple[MovablePart, ...], list[str]]:
    """PartNet labels a door's lever as a door hinged on the door (Door 8867): such a part is
    GAPartNet's `hinge_handle`, a holdable of the door it is mounted on. (parts, lever links)."""
    fixed, levers = [], []
    for part in parts:
        parent = parts[part.parent_part - 1] if part.parent_part else None
        if (part.semantic == "hinge_door" and parent is not None
                and parent.semantic == "hinge_door"):
            part = replace(part, semantic="hinge_handle")
            levers.append(part.link)
        fixed.append(part)
    return tuple(fixed), levers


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


def _notes(urdf: Urdf, semantics: dict[str, Semantic], absent: list[Semantic]) -> list[str]:
    """One line each: frozen joints, semantics rows of absent links, continuous joints."""
    above = urdf.parent_joint()
    notes = [f"{r.link} ({r.joint_kind} {r.label} in semantics) has a fixed joint: static"
             for r in semantics.values()
             if r.joint_kind in _MOVING_KINDS and r.link in above
             and above[r.link].type == "fixed"]
    notes += [f"{r.link} ({r.joint_kind} {r.label} in semantics) is not in the URDF: left out"
              for r in absent]
    continuous = sorted((j.name for j in urdf.joints if j.continuous), key=natural_key)
    if continuous:
        notes.append(f"continuous joint(s) {', '.join(map(repr, continuous))} treated as "
                     "revolute on [-pi, pi]")
    return notes


def default_derived_dir() -> Path:
    """Where derived URDFs go when the caller names no folder: the user's cache."""
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return cache / "vitacman" / "derived_urdf"


def _write_if_changed(path: Path, text: str) -> None:
    """Write `text` to `path` unless it already holds it (a temporary name, then a rename)."""
    if path.is_file() and path.read_text() == text:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _derive_handles(folder: Path, urdf: Urdf, derived_dir: Path | None
                    ) -> tuple[Urdf, Path, dict[str, str]]:
    """PartNet's handles split off (`split_off_handles`) into `<derived_dir>/<id>/`;
    (URDF, its path, {handle link: the link it came from}). No handle: the source unchanged."""
    handles = read_handle_meshes(folder)
    derived, owner = split_off_handles(urdf, handles, folder)
    if not owner:
        return urdf, folder / MOBILITY_URDF, {}
    root = derived_dir if derived_dir is not None else default_derived_dir()
    digest = hashlib.sha256(str(folder).encode()).hexdigest()[:8]
    path = Path(root) / f"{folder.name}-{digest}" / DERIVED_URDF
    _write_if_changed(path, urdf_to_string(derived))
    return derived, path, owner


def load_object(folder: str | Path, derived_dir: str | Path | None = None,
                extra_categories: bool = False) -> ObjectModel:
    """Read a PartNet-Mobility folder; bad input raises AssetError naming the file.

    `derived_dir`: where the URDF with PartNet's handles split off is written (objects without
    GAPartNet files; default: the user's cache). `extra_categories`: a `model_cat` outside the
    paper's eight loads as an extra category instead of raising UnknownCategoryError.
    """
    folder = Path(folder).resolve()
    if not folder.is_dir():
        raise AssetError(folder, "object folder not found")
    category, meta, extra = read_model_cat(folder, extra_categories)
    annotated = (folder / GAPARTNET_URDF).is_file()
    if not annotated and (folder / GAPARTNET_LINKS).is_file():
        raise AssetError(folder / GAPARTNET_LINKS, f"present without {GAPARTNET_URDF}")
    urdf_path = folder / (GAPARTNET_URDF if annotated else MOBILITY_URDF)
    urdf = read_urdf(urdf_path)
    links = {link.name for link in urdf.links}
    absent: list[Semantic] = []
    semantics = read_semantics(folder / (GAPARTNET_SEMANTICS if annotated else SEMANTICS), links,
                               None if annotated else absent)
    labels = {link: row.label for link, row in semantics.items()}
    handles, source = {}, ""
    if annotated:
        if not (folder / GAPARTNET_LINKS).is_file():
            raise AssetError(folder / GAPARTNET_LINKS, f"not found, but {GAPARTNET_URDF} is")
        gaparts = read_part_annotations(folder / GAPARTNET_LINKS, links)
        labels.update({link: part.category for link, part in gaparts.items()})
        handles = {link: p.category for link, p in gaparts.items() if p.category in HANDLE_CLASSES}
        source = "gapartnet"
    elif has_hierarchy(folder):
        urdf, urdf_path, owner = _derive_handles(folder, urdf, derived_dir)
        handles = dict.fromkeys(owner, PARTNET_HANDLE)
        source = "partnet_hierarchy" if owner else ""
    notes = _notes(urdf, semantics, absent)
    if notes:
        warnings.warn(f"{folder.name}: " + "; ".join(notes), stacklevel=2)
    movable = _movable_parts(urdf, labels, classify=not annotated)
    if not annotated:
        movable, levers = _levers(movable)
        handles.update(dict.fromkeys(levers, "hinge_handle"))
        source = "partnet_hierarchy" if handles else ""
    part_of_joint = {p.joint_name: p.part_id for p in movable}
    return ObjectModel(
        object_id=folder.name,
        category=category,
        source="procedural" if meta.get("source") == PROCEDURAL_SOURCE else "partnet_mobility",
        urdf_path=str(urdf_path),
        root_link=urdf.root,
        movable_parts=movable,
        holdable_parts=_holdable_parts(urdf, handles, part_of_joint),
        handles_annotated=bool(source),
        handle_source=source,
        source_folder=str(folder) if urdf_path.parent != folder else "",
        extra=extra,
        notes=tuple(notes),
    )
