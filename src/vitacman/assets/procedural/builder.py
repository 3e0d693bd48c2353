"""ObjectBuilder: author an articulated object in its object frame; get its PartNet-style files.

Object frame (as PartNet-Mobility objects load in SAPIEN): z up, the front faces -x, the origin
at the centre of the body's box. Geometry is placed in the object frame at rest; each link's
frame is a translation of it (its joint origin: the hinge line for a revolute part, the front
centre for a prismatic one), so joint axes are the same in the joint and object frames.

Links are named as in PartNet-Mobility: `base` (no geometry), then link_0 (the body) and the
moving parts in creation order, then the handles; joint_i is the joint above link_i.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vitacman.assets.gapartnet import PartAnnotation, Semantic
from vitacman.assets.mesh import Primitive
from vitacman.assets.urdf import Joint, Link, MeshRef, Urdf

ROOT = "base"
BODY = "body"
_KIND = {"fixed": "heavy", "revolute": "hinge", "prismatic": "slider"}


def rotation_to(direction: str) -> np.ndarray:
    """(3, 3) rotation taking z to the axis `direction` ("x", "y" or "z")."""
    return {
        "x": np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]]),
        "y": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
        "z": np.eye(3),
    }[direction]


def rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass
class Piece:
    """One primitive of a link, posed in the object frame at rest."""

    primitive: Primitive
    material: str
    name: str


@dataclass
class PartLink:
    """A link under construction; `origin` is its frame's origin in the object frame."""

    key: str
    parent: str | None
    label: str
    gapart: str
    joint_type: str
    axis: np.ndarray
    origin: np.ndarray
    lower: float
    upper: float
    outward: np.ndarray
    handle: bool
    pieces: list[Piece] = field(default_factory=list)


@dataclass(frozen=True)
class ObjectSpec:
    """A finished object: both URDFs, semantics, GAPartNet annotations, meshes, materials.

    `pieces[link]` are the link's primitives in its own frame; `handle_parent[link]` is the
    link each handle is fixed to (or hinged on, for a lever).
    """

    object_id: str
    category: str
    annotated: Urdf
    mobility: Urdf
    semantics: tuple[Semantic, ...]
    gapartnet_semantics: tuple[Semantic, ...]
    parts: dict[str, PartAnnotation]
    pieces: dict[str, tuple[Piece, ...]]
    mesh_files: dict[str, tuple[str, ...]]
    colors: dict[str, tuple[float, float, float]]
    handle_parent: dict[str, str]


class ObjectBuilder:
    """Collects links and primitives; `finish()` names them and builds the URDFs."""

    def __init__(self, object_id: str, category: str, body_label: str) -> None:
        self.object_id, self.category = object_id, category
        self.colors: dict[str, tuple[float, float, float]] = {}
        self.links: dict[str, PartLink] = {}
        self.link(BODY, parent=None, label=body_label)

    def link(
        self,
        key: str,
        *,
        parent: str | None,
        label: str,
        gapart: str = "",
        joint: str = "fixed",
        axis=(1.0, 0.0, 0.0),
        origin=(0.0, 0.0, 0.0),
        limits=(0.0, 0.0),
        outward=(-1.0, 0.0, 0.0),
        handle: bool = False,
    ) -> str:
        """Add a link below `parent` (None: the body, fixed to the root). Returns its key."""
        if key in self.links:
            raise ValueError(f"duplicate link key {key!r}")
        if parent is not None and parent not in self.links:
            raise ValueError(f"unknown parent link {parent!r}")
        if handle and joint != "fixed" and not gapart:
            raise ValueError("a hinged handle needs its GAPartNet class")
        if handle and joint == "fixed":
            origin = self.links[parent].origin  # in its parent's frame: merged by a mesh move
        self.links[key] = PartLink(
            key,
            parent,
            label,
            gapart,
            joint,
            np.asarray(axis, float),
            np.round(np.asarray(origin, float), 6),
            float(limits[0]),
            float(limits[1]),
            np.asarray(outward, float),
            handle,
        )
        return key

    def box(self, key: str, center, size, material: str, name: str, R=None) -> None:
        """An axis-aligned (or R-rotated) box of full extents `size` centred at `center`."""
        self._add(
            key, Primitive("box", tuple(float(s) for s in size), _pose(center, R)), material, name
        )

    def cylinder(self, key: str, center, radius, length, direction: str, material: str, name: str):
        """A cylinder with its axis along "x", "y" or "z", centred at `center`."""
        size = (2 * float(radius), 2 * float(radius), float(length))
        self._add(
            key, Primitive("cylinder", size, _pose(center, rotation_to(direction))), material, name
        )

    def _add(self, key: str, primitive: Primitive, material: str, name: str) -> None:
        if material not in self.colors:
            raise ValueError(f"material {material!r} has no colour")
        self.links[key].pieces.append(Piece(primitive, material, name))

    def finish(self) -> ObjectSpec:
        """Name links as PartNet does and build both URDFs (handles split off or merged)."""
        empty = [k for k, link in self.links.items() if not link.pieces]
        if empty:
            raise ValueError(f"links without geometry: {empty}")
        order = [k for k, v in self.links.items() if not v.handle] + [
            k for k, v in self.links.items() if v.handle
        ]
        name = {key: f"link_{i}" for i, key in enumerate(order)}
        pieces, refs, counter = {}, {}, 0
        for key in order:
            link = self.links[key]
            shift = np.eye(4)
            shift[:3, 3] = -link.origin
            pieces[name[key]] = tuple(
                Piece(
                    Primitive(p.primitive.kind, p.primitive.size, shift @ p.primitive.pose),
                    p.material,
                    p.name,
                )
                for p in link.pieces
            )
            refs[name[key]] = tuple(
                MeshRef(f"textured_objs/original-{counter + i}.obj", name=f"{p.name}-{counter + i}")
                for i, p in enumerate(link.pieces)
            )
            counter += len(link.pieces)

        def joint_of(i: int, key: str) -> Joint:
            link = self.links[key]
            parent_origin = self.links[link.parent].origin if link.parent else np.zeros(3)
            return Joint(
                name=f"joint_{i}",
                type=link.joint_type,
                parent=name[link.parent] if link.parent else ROOT,
                child=name[key],
                xyz=tuple(float(v) for v in np.round(link.origin - parent_origin, 6)),
                axis=tuple(float(v) for v in link.axis),
                lower=link.lower,
                upper=link.upper,
            )

        joints = tuple(joint_of(i, key) for i, key in enumerate(order))
        annotated = Urdf(
            self.object_id,
            (Link(ROOT), *(Link(name[k], refs[name[k]], refs[name[k]]) for k in order)),
            joints,
        )
        mobility = _merge_fixed_handles(annotated, {name[k] for k in order if self.links[k].handle})
        semantics = tuple(_semantic(name[k], self.links[k]) for k in order)
        parts = {
            name[k]: PartAnnotation(name[k], v.gapart, _bbox(self.links[k]))
            for k, v in self.links.items()
            if v.gapart
        }
        handle_parent = {name[k]: name[v.parent] for k, v in self.links.items() if v.handle}
        return ObjectSpec(
            self.object_id,
            self.category,
            annotated,
            mobility,
            tuple(s for s in semantics if s.link in {link.name for link in mobility.links}),
            semantics,
            parts,
            pieces,
            {link: tuple(r.filename for r in rs) for link, rs in refs.items()},
            dict(self.colors),
            handle_parent,
        )


def _pose(center, R=None) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.eye(3) if R is None else R
    T[:3, 3] = center
    return T


def _semantic(link_name: str, link: PartLink) -> Semantic:
    kind = "fixed" if link.handle and link.joint_type == "fixed" else _KIND[link.joint_type]
    return Semantic(link_name, kind, link.label)


def _merge_fixed_handles(urdf: Urdf, handles: set[str]) -> Urdf:
    """The PartNet-Mobility form: fixed handle links folded into the link they are fixed to.

    A handle's frame equals its parent's only if its joint origin is zero; the builder places
    fixed handles in their parent's frame, so the merge just moves the meshes.
    """
    fixed = {j.child: j for j in urdf.joints if j.child in handles and j.type == "fixed"}
    merged = []
    for link in urdf.links:
        if link.name in fixed:
            continue
        extra = [urdf.link(c) for c, j in fixed.items() if j.parent == link.name]
        merged.append(
            Link(
                link.name,
                link.visuals + tuple(m for e in extra for m in e.visuals),
                link.collisions + tuple(m for e in extra for m in e.collisions),
            )
        )
    return Urdf(urdf.name, tuple(merged), tuple(j for j in urdf.joints if j.child not in fixed))


def _bbox(link: PartLink) -> tuple[tuple[float, float, float], ...]:
    """8 corners of the link's box in the object frame, outward face (0-3) first."""
    vertices = np.vstack([p.primitive.mesh()[0] for p in link.pieces])
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    n = link.outward
    axis = int(np.argmax(np.abs(n)))
    u_axis, v_axis = [a for a in range(3) if a != axis]
    front = hi[axis] if n[axis] > 0 else lo[axis]
    back = lo[axis] if n[axis] > 0 else hi[axis]
    corners = []
    for depth in (front, back):
        for u, v in (
            (lo[u_axis], hi[v_axis]),
            (lo[u_axis], lo[v_axis]),
            (hi[u_axis], lo[v_axis]),
            (hi[u_axis], hi[v_axis]),
        ):
            c = np.empty(3)
            c[axis], c[u_axis], c[v_axis] = depth, u, v
            corners.append(tuple(float(x) for x in c))
    return tuple(corners)
