"""Building blocks of procedural objects, placed in the object frame (z up, front faces -x).

Boxes are given by their corners `lo`, `hi` (3,) in the object frame. "left" and "right" are as
seen from the front: the viewer looks along +x, so "left" is +y and "right" is -y.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from vitacman.assets.procedural.builder import ObjectBuilder, rotation_z
from vitacman.assets.procedural.sampler import Sampler

# the edge a hinged panel turns about, as (axis index, side): side +1 is the upper bound
HINGE_EDGES = {
    "left": (1, 1),
    "right": (1, -1),
    "top": (2, 1),
    "bottom": (2, -1),
    "back": (0, 1),
    "front": (0, -1),
}
OPPOSITE = {"left": "right", "right": "left", "top": "bottom", "bottom": "top", "back": "front"}
_AXIS_NAMES = "xyz"


def unit(axis: int, sign: float = 1.0) -> np.ndarray:
    v = np.zeros(3)
    v[axis] = sign
    return v


def _extent(e, n, w, along: float, out: float, across: float) -> np.ndarray:
    """(3,) full extents of an axis-aligned box measuring `along` on the axis e, `out` on n and
    `across` on w (e, n, w: orthogonal unit axis vectors)."""
    return np.abs(e) * along + np.abs(n) * out + np.abs(w) * across


class Parts:
    """Bodies, doors, drawers and handles on one ObjectBuilder, drawing sizes from a Sampler.

    `common` holds the shared ranges (conf/assets/common): `gap`, `flip_axis_probability`,
    `hinge_depth` and the `handles` geometry.
    """

    def __init__(self, builder: ObjectBuilder, sampler: Sampler, common: Mapping) -> None:
        self.b, self.s, self.common = builder, sampler, common
        self.gap = sampler.uniform(common["gap"])
        self._count = 0

    def key(self, stem: str) -> str:
        """A fresh link key."""
        self._count += 1
        return f"{stem}_{self._count}"

    # ------------------------------------------------------------------------------ fixed parts

    def slab(self, link: str, lo, hi, material: str, name: str) -> None:
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        self.b.box(link, (lo + hi) / 2, hi - lo, material, name)

    def shell(self, link: str, lo, hi, t: float, material: str, open_faces=("front",)):
        """A five- (or fewer-) sided carcass of panel thickness t; returns the cavity (lo, hi).

        `open_faces` names the sides without a panel among front, back, left, right, top, bottom.
        """
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        c_lo, c_hi = lo.copy(), hi.copy()
        for face, axis, side in (
            ("left", 1, 1),
            ("right", 1, -1),
            ("top", 2, 1),
            ("bottom", 2, -1),
            ("back", 0, 1),
            ("front", 0, -1),
        ):
            if face in open_faces:
                continue
            p_lo, p_hi = c_lo.copy(), c_hi.copy()
            if side > 0:
                p_lo[axis] = c_hi[axis] - t
                c_hi[axis] -= t
            else:
                p_hi[axis] = c_lo[axis] + t
                c_lo[axis] += t
            self.slab(link, p_lo, p_hi, material, f"{face}_panel")
        return c_lo, c_hi

    def feet(self, link: str, lo, hi, height: float, material: str, style: str) -> None:
        """Four feet (cylinders) or a recessed plinth under the footprint lo..hi at z = lo[2]."""
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        z = lo[2] - height / 2
        if style == "plinth":
            setback = min(0.05, (hi[0] - lo[0]) / 4)
            self.slab(
                link,
                (lo[0] + setback, lo[1] + 0.01, lo[2] - height),
                (hi[0] - 0.01, hi[1] - 0.01, lo[2]),
                material,
                "plinth",
            )
            return
        radius = min(0.025, (hi[1] - lo[1]) / 10)
        for x in (lo[0] + 2 * radius, hi[0] - 2 * radius):
            for y in (lo[1] + 2 * radius, hi[1] - 2 * radius):
                self.b.cylinder(link, (x, y, z), radius, height, "z", material, "foot")

    def ring(
        self,
        link: str,
        center,
        radius: float,
        t: float,
        z0: float,
        z1: float,
        material: str,
        segments: int = 16,
    ) -> None:
        """A round wall from z0 to z1 of thickness t as `segments` tangent boxes (convex each)."""
        width = 2 * radius * np.tan(np.pi / segments) + t * np.tan(np.pi / segments)
        for i in range(segments):
            angle = 2 * np.pi * i / segments
            c = np.array(
                [
                    center[0] + (radius - t / 2) * np.cos(angle),
                    center[1] + (radius - t / 2) * np.sin(angle),
                    (z0 + z1) / 2,
                ]
            )
            self.b.box(link, c, (t, width, z1 - z0), material, "wall", R=rotation_z(angle))

    # ---------------------------------------------------------------------------- moving parts

    def movable(self, key, parent, joint, axis, origin, upper, label, gapart, outward=(-1, 0, 0)):
        """A revolute or prismatic link opening on [0, upper] (or, axis flipped, [-upper, 0])."""
        axis = np.asarray(axis, float)
        limits = (0.0, upper)
        if self.s.chance(self.common["flip_axis_probability"]):
            axis, limits = -axis, (-upper, 0.0)
        return self.b.link(
            key,
            parent=parent,
            label=label,
            gapart=gapart,
            joint=joint,
            axis=axis,
            origin=origin,
            limits=limits,
            outward=outward,
        )

    def hinged_panel(
        self,
        parent,
        lo,
        hi,
        hinge: str,
        upper: float,
        material: str,
        outward=(-1, 0, 0),
        label="rotation_door",
        gapart="hinge_door",
        hinge_depth=None,
        disc=False,
    ) -> str:
        """A door or lid lo..hi (a box, or with `disc` the round plate inscribed in it) turning
        about its `hinge` edge ("left", "right", "top", "bottom", "back") so that it opens
        towards `outward`. The axis lies on that edge, at a fraction `hinge_depth` (0: the inner
        face, 1: the outer face) of the panel's thickness; default: `common.hinge_depth`."""
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        n = np.asarray(outward, float)
        edge_axis, side = HINGE_EDGES[hinge]
        thick = int(np.argmax(np.abs(n)))
        inner, outer = (lo[thick], hi[thick]) if n[thick] > 0 else (hi[thick], lo[thick])
        depth = self.s.uniform(self.common["hinge_depth"]) if hinge_depth is None else hinge_depth
        origin = (lo + hi) / 2
        origin[edge_axis] = hi[edge_axis] if side > 0 else lo[edge_axis]
        origin[thick] = inner + depth * (outer - inner)
        into_panel = unit(edge_axis, -side)
        key = self.key(label)
        self.movable(
            key, parent, "revolute", np.cross(into_panel, n), origin, upper, label, gapart, n
        )
        if disc:
            radius = min(hi[a] - lo[a] for a in range(3) if a != thick) / 2
            self.b.cylinder(
                key,
                (lo + hi) / 2,
                radius,
                hi[thick] - lo[thick],
                _AXIS_NAMES[thick],
                material,
                label,
            )
        else:
            self.slab(key, lo, hi, material, label)
        return key

    def drawer(
        self,
        parent,
        front_lo,
        front_hi,
        box_lo,
        box_hi,
        wall: float,
        extension: float,
        material: str,
        label="drawer",
        gapart="slider_drawer",
    ) -> str:
        """A drawer sliding out along -x: its front panel and an open box behind it.

        The box spans box_lo..box_hi (its front touches the panel's back face); the drawer opens
        by `extension` times the box depth.
        """
        front_lo, front_hi = np.asarray(front_lo, float), np.asarray(front_hi, float)
        box_lo, box_hi = np.asarray(box_lo, float), np.asarray(box_hi, float)
        origin = (front_lo + front_hi) / 2
        origin[0] = front_lo[0]
        key = self.key(label)
        self.movable(
            key,
            parent,
            "prismatic",
            (-1, 0, 0),
            origin,
            extension * (box_hi[0] - box_lo[0]),
            label,
            gapart,
        )
        self.slab(key, front_lo, front_hi, material, "drawer_front")
        self.shell(key, box_lo, box_hi, wall, material, open_faces=("front", "top"))
        return key

    # --------------------------------------------------------------------------------- handles

    def handle(
        self,
        parent: str,
        style: str,
        anchor,
        along,
        outward,
        max_length: float,
        length=None,
        material="handle",
    ) -> str:
        """A handle fixed to `parent` on its face through `anchor`, protruding along `outward`.

        style: "bar" (a grip on two posts, along `along`), "knob" (a stem and a cap), "edge" (a
        lip along `along`, flush with the panel edge the anchor sits on) or "lever" (a rose and
        a bar pointing along `along`). Lengths are capped at `max_length`.
        """
        cfg = self.common["handles"][style]
        a, e, n = np.asarray(anchor, float), np.asarray(along, float), np.asarray(outward, float)
        w = np.cross(n, e)
        key = self.key("handle")
        gapart = "round_fixed_handle" if style == "knob" else "line_fixed_handle"
        self.b.link(key, parent=parent, label="handle", gapart=gapart, outward=n, handle=True)
        self._handle_shape(key, style, cfg, a, e, n, w, max_length, material, length)
        return key

    def lever(
        self, parent: str, anchor, toward, outward, upper: float | None, material="handle"
    ) -> str:
        """A door lever: fixed, or (upper given) turning about its rose axis by up to `upper`,
        pushed down at its free end."""
        cfg = self.common["handles"]["lever"]
        a, e, n = np.asarray(anchor, float), np.asarray(toward, float), np.asarray(outward, float)
        key = self.key("handle")
        if upper is None:
            self.b.link(
                key,
                parent=parent,
                label="handle",
                gapart="line_fixed_handle",
                outward=n,
                handle=True,
            )
        else:
            axis = np.cross(e, (0.0, 0.0, -1.0))  # turns the free end downwards
            self.b.link(
                key,
                parent=parent,
                label="handle",
                gapart="hinge_handle",
                joint="revolute",
                axis=axis,
                origin=a,
                limits=(0.0, upper),
                outward=n,
                handle=True,
            )
        self._handle_shape(key, "lever", cfg, a, e, n, np.cross(n, e), np.inf, material)
        return key

    def _handle_shape(self, key, style, cfg, a, e, n, w, max_length, material, length=None) -> None:
        s = self.s
        n_axis = _AXIS_NAMES[int(np.argmax(np.abs(n)))]
        if style == "knob":
            r, cap, rs, stem = (
                s.uniform(cfg[k]) for k in ("radius", "length", "stem_radius", "standoff")
            )
            self.b.cylinder(key, a + n * stem / 2, rs, stem, n_axis, material, "knob_stem")
            self.b.cylinder(key, a + n * (stem + cap / 2), r, cap, n_axis, material, "knob")
            return
        length = min(s.uniform(length or cfg["length"]), max_length)
        thick = s.uniform(cfg["thickness"])
        if style == "edge":
            depth = s.uniform(cfg["depth"])
            self.b.box(
                key,
                a + n * depth / 2,
                _extent(e, n, w, length, depth, thick),
                material,
                "edge_pull",
            )
            return
        standoff = s.uniform(cfg["standoff"])
        if style == "bar":
            self.b.box(
                key,
                a + n * (standoff + thick / 2),
                _extent(e, n, w, length, thick, thick),
                material,
                "bar",
            )
            for sign in (-1, 1):
                post = a + e * sign * (length / 2 - thick / 2) + n * standoff / 2
                self.b.box(
                    key,
                    post,
                    _extent(e, n, w, thick, standoff, thick),
                    material,
                    "post",
                )
            return
        rose = s.uniform(cfg["rose_radius"])
        self.b.cylinder(key, a + n * 0.005, rose, 0.01, n_axis, material, "rose")
        self.b.cylinder(
            key,
            a + n * (0.01 + (standoff - 0.01) / 2),
            thick / 2,
            standoff - 0.01,
            n_axis,
            material,
            "neck",
        )
        self.b.box(
            key,
            a + e * (length / 2 - thick / 2) + n * (standoff + thick / 2),
            _extent(e, n, w, length, thick, thick),
            material,
            "lever",
        )

    def panel_handle(
        self,
        panel: str,
        lo,
        hi,
        free_edge: str,
        styles: Mapping[str, float],
        outward=(-1, 0, 0),
        length=None,
    ) -> str:
        """A handle on the outer face of panel lo..hi near its `free_edge` (a HINGE_EDGES name,
        or "center" for drawers), running parallel to that edge, at a random position along it
        (`handles.position`, a fraction of the edge) or centred on a drawer."""
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        n = np.asarray(outward, float)
        style = self.s.choice(styles)
        thick = int(np.argmax(np.abs(n)))
        anchor = (lo + hi) / 2
        anchor[thick] = hi[thick] if n[thick] > 0 else lo[thick]
        if free_edge == "center":
            along = unit(1)
            if style == "edge":
                anchor[2] = hi[2] - self.common["handles"]["edge"]["thickness"][1] / 2
        else:
            edge_axis, side = HINGE_EDGES[free_edge]
            inset = (
                self.common["handles"]["edge"]["thickness"][1] / 2
                if style == "edge"
                else self.s.uniform(self.common["handles"]["inset"])
            )
            anchor[edge_axis] = (hi if side > 0 else lo)[edge_axis] - side * inset
            along = unit(next(a for a in range(3) if a not in (edge_axis, thick)))
        run = int(np.argmax(along))
        f = 0.5 if free_edge == "center" else self.s.uniform(self.common["handles"]["position"])
        anchor[run] = lo[run] + f * (hi[run] - lo[run])
        room = 1.8 * min(f, 1 - f) * (hi[run] - lo[run])
        return self.handle(panel, style, anchor, along, n, max_length=room, length=length)
