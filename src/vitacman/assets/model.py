"""ObjectModel: what the rest of the platform knows of an articulated object.

Frames: every axis and origin is in the object frame, the frame of the URDF's root link, with
every joint at 0. Units: metres and radians.

Movable parts are numbered k = 1..K in the natural order of their joint names (digits compare as
numbers: joint_2 < joint_10). Those numbers are the segmentation ids: movable id m = k on the
points of part k, holdable id h = k on the handle points of part k.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

SOURCES = ("procedural", "partnet_mobility")


def _vec3(values) -> tuple[float, float, float]:
    x, y, z = (float(v) for v in values)
    return (x, y, z)


@dataclass(frozen=True)
class MovablePart:
    """One movable part k: the child link of a revolute or prismatic joint.

    links: the joint's child link first, then every link rigidly attached to it (through fixed
    joints), handles included. Links behind a further movable joint belong to that joint's part,
    whose `parent_part` is k. `axis` (unit) and `origin` (a point on the axis, the joint frame's
    origin) are in the object frame; limits are radians (revolute) or metres (prismatic).
    A URDF `continuous` joint becomes a revolute part on [-pi, pi] with `continuous` set.
    """

    part_id: int
    joint_name: str
    joint_type: str
    links: tuple[str, ...]
    axis: tuple[float, float, float]
    origin: tuple[float, float, float]
    lower: float
    upper: float
    semantic: str = ""
    parent_part: int = 0
    continuous: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "links", tuple(self.links))
        object.__setattr__(self, "axis", _vec3(self.axis))
        object.__setattr__(self, "origin", _vec3(self.origin))

    @property
    def link(self) -> str:
        """The joint's child link."""
        return self.links[0]


@dataclass(frozen=True)
class HoldablePart:
    """A handle: its links, its GAPartNet class, and the movable part k it opens."""

    links: tuple[str, ...]
    part_id: int
    semantic: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "links", tuple(self.links))


@dataclass(frozen=True)
class ObjectModel:
    """An articulated object: identity, URDF, movable parts (k = 1..K) and handles.

    `handle_source` says where the handles came from: "gapartnet" (its annotated URDF),
    "partnet_hierarchy" (PartNet's own part tree: the handle meshes split off into links of a
    derived URDF, written outside the object's folder, `source_folder`) or "" (no annotation:
    handles are not separate links, and `holdable_parts` is empty because nothing marks them,
    not because the object has none). `extra`: a category outside the paper's eight (held out,
    test only). `notes`: what the loader changed or ignored (frozen joints, links missing from
    the URDF, continuous joints), one line each.
    """

    object_id: str
    category: str
    source: str
    urdf_path: str
    root_link: str
    movable_parts: tuple[MovablePart, ...] = field(default_factory=tuple)
    holdable_parts: tuple[HoldablePart, ...] = field(default_factory=tuple)
    handles_annotated: bool = False
    handle_source: str = ""
    source_folder: str = ""
    extra: bool = False
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise ValueError(f"ObjectModel.source must be one of {SOURCES}, got {self.source!r}")
        ids = [p.part_id for p in self.movable_parts]
        if ids != list(range(1, len(ids) + 1)):
            raise ValueError(f"movable part ids must be 1..K in order, got {ids}")
        object.__setattr__(self, "urdf_path", str(self.urdf_path))
        object.__setattr__(self, "movable_parts", tuple(self.movable_parts))
        object.__setattr__(self, "holdable_parts", tuple(self.holdable_parts))
        object.__setattr__(self, "notes", tuple(self.notes))
        object.__setattr__(self, "source_folder", str(self.source_folder))

    @property
    def folder(self) -> Path:
        """The object's folder: `source_folder` where the URDF was derived elsewhere, else the
        URDF's directory."""
        return Path(self.source_folder or Path(self.urdf_path).parent)

    @property
    def joint_types(self) -> tuple[str, ...]:
        """The joint type of each movable part, in part order."""
        return tuple(p.joint_type for p in self.movable_parts)

    def part(self, part_id: int) -> MovablePart:
        """Movable part k (1-based)."""
        if not 1 <= part_id <= len(self.movable_parts):
            raise KeyError(f"{self.object_id} has movable parts 1..{len(self.movable_parts)}")
        return self.movable_parts[part_id - 1]

    def handles_of(self, part_id: int) -> tuple[HoldablePart, ...]:
        """The handles that open movable part k."""
        return tuple(h for h in self.holdable_parts if h.part_id == part_id)

    def to_dict(self) -> dict:
        """A JSON-ready dict (tuples become lists)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> ObjectModel:
        """Inverse of `to_dict`."""
        data = dict(data)
        data["movable_parts"] = tuple(MovablePart(**p) for p in data.get("movable_parts", ()))
        data["holdable_parts"] = tuple(HoldablePart(**h) for h in data.get("holdable_parts", ()))
        return cls(**data)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> ObjectModel:
        return cls.from_dict(json.loads(text))
