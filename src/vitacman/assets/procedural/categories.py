"""One builder per category: sample sizes and layout from the category's config, place parts.

Each builder takes the Parts toolbox (a fresh ObjectBuilder inside) and the category's ranges
(conf/assets/<category>/default.yaml). Object frame: z up, the front faces -x, origin at the
centre of the object's box (handles and feet aside). Every object gets at least one movable
part with a handle.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import NamedTuple

import numpy as np

from vitacman.assets.procedural.builder import BODY
from vitacman.assets.procedural.parts import OPPOSITE, Parts, unit

_ROW_WEIGHT = {
    "drawer": 1.0,
    "single_door": 2.5,
    "double_door": 2.5,
    "sliding_doors": 2.5,
    "open": 1.5,
    "flap_door": 1.5,
}
_X, _Y, _Z = unit(0), unit(1), unit(2)


def _dims(P: Parts, p: Mapping, *names: str) -> list[float]:
    return [P.s.uniform(p[n]) for n in names]


def _carcass(width: float, depth: float, height: float, base: float):
    """Corners of a carcass standing on a base of height `base`, the whole centred at 0."""
    return np.array([-depth / 2, -width / 2, -height / 2 + base]), np.array(
        [depth / 2, width / 2, height / 2]
    )


class _Cabinet(NamedTuple):
    """A sampled box category's carcass: outer size (m), panel thickness t, front thickness ft,
    the carcass's outer corners lo/hi and its cavity's cav_lo/cav_hi (object frame)."""

    width: float
    depth: float
    height: float
    t: float
    ft: float
    lo: np.ndarray
    hi: np.ndarray
    cav_lo: np.ndarray
    cav_hi: np.ndarray


def _cabinet(P: Parts, p: Mapping, base_height: str, base_style: str) -> _Cabinet:
    """The opening of the box categories: sample the size, the panel and front thickness and the
    height of the base (`p[base_height]`), shell the carcass standing on that base and add the
    base itself (`base_style`: "feet" or "plinth")."""
    width, depth, height, t, ft, base = _dims(
        P, p, "width", "depth", "height", "panel", "front_thickness", base_height
    )
    lo, hi = _carcass(width, depth, height, base)
    cav_lo, cav_hi = P.shell(BODY, lo, hi, t, "body")
    P.feet(BODY, lo, hi, base, "dark", base_style)
    return _Cabinet(width, depth, height, t, ft, lo, hi, cav_lo, cav_hi)


def _split(a: float, b: float, weights, t: float) -> list[tuple[float, float]]:
    """Openings from a to b in proportion to `weights`, separated by dividers of thickness t."""
    weights = np.asarray(weights, float)
    sizes = weights / weights.sum() * (b - a - t * (len(weights) - 1))
    starts = a + np.concatenate([[0.0], np.cumsum(sizes[:-1] + t)])
    return [(float(s), float(s + size)) for s, size in zip(starts, sizes, strict=True)]


def _overlay(x_front: float, y: tuple, z: tuple, t: float, gap: float, thickness: float):
    """An overlay front over the opening y x z of a carcass with panels/dividers of thickness t:
    it covers half of each surrounding panel, keeps gap/2 to its neighbours and `gap` to the
    carcass face x_front."""
    lo = np.array([x_front - gap - thickness, y[0] - t / 2 + gap / 2, z[0] - t / 2 + gap / 2])
    hi = np.array([x_front - gap, y[1] + t / 2 - gap / 2, z[1] + t / 2 - gap / 2])
    return lo, hi


def _door(
    P: Parts, p: Mapping, lo, hi, hinge: str, material: str = "front", upper: str = "door_upper"
) -> str:
    """A door lo..hi turning about its `hinge` edge up to a draw from `p[upper]`, its handle
    near the opposite edge."""
    door = P.hinged_panel(BODY, lo, hi, hinge, P.s.uniform(p[upper]), material)
    P.panel_handle(door, lo, hi, OPPOSITE[hinge], p["handles"], length=p.get("handle_length"))
    return door


def _drawer(P: Parts, p: Mapping, front_lo, front_hi, opening_lo, opening_hi, wall: float) -> str:
    """A drawer: its front panel, and its box inside the opening (shrunk by the gap) behind it."""
    g = P.gap
    box_lo = np.array([front_hi[0], opening_lo[1] + g, opening_lo[2] + g])
    box_hi = np.array([opening_hi[0], opening_hi[1] - g, opening_hi[2] - 2 * g])
    drawer = P.drawer(
        BODY, front_lo, front_hi, box_lo, box_hi, wall, P.s.uniform(p["drawer_extension"]), "front"
    )
    P.panel_handle(drawer, front_lo, front_hi, "center", p["handles"])
    return drawer


def _inset(x_front: float, y: tuple, z: tuple, gap: float, thickness: float):
    """An inset front inside the opening y x z, flush with the carcass face x_front (as a
    table's drawers sit in its apron), keeping `gap` to the opening's edges."""
    lo = np.array([x_front, y[0] + gap, z[0] + gap])
    hi = np.array([x_front + thickness, y[1] - gap, z[1] - gap])
    return lo, hi


def _carcass_drawer(
    P: Parts, p: Mapping, x_front: float, x_back: float, y, z, t: float, ft: float, wall: float,
    inset: bool = False,
):
    """A drawer in the carcass opening y x z, its front over the opening (`_overlay`) or inside
    it (`inset`, `_inset`), its box reaching back to x_back."""
    g = P.gap
    f_lo, f_hi = _inset(x_front, y, z, g, ft) if inset else _overlay(x_front, y, z, t, g, ft)
    return _drawer(P, p, f_lo, f_hi, (f_hi[0], y[0], z[0]), (x_back, y[1], z[1]), wall)


def _shelves(
    P: Parts, cav_lo, cav_hi, z0: float, z1: float, count: int, t: float, material="body"
) -> None:
    """`count` shelves evenly spaced between z0 and z1, set back 1 cm from the front."""
    for z in np.linspace(z0, z1, count + 2)[1:-1]:
        P.slab(
            BODY,
            (cav_lo[0] + 0.01, cav_lo[1], z - t / 2),
            (cav_hi[0], cav_hi[1], z + t / 2),
            material,
            "shelf",
        )


def storage_furniture(P: Parts, p: Mapping) -> None:
    s, g = P.s, P.gap
    width, depth, height, t, ft = _dims(
        P, p, "width", "depth", "height", "panel", "front_thickness"
    )
    base = s.choice(p["base"])
    base_h = s.uniform(p["base_height"]) if base != "none" else 0.0
    lo, hi = _carcass(width, depth, height, base_h)
    cav_lo, cav_hi = P.shell(BODY, lo, hi, t, "body")
    if base != "none":
        P.feet(BODY, lo, hi, base_h, "body", base)
    most = max(1, int((cav_hi[2] - cav_lo[2] + t) // (p["row_min_height"] + t)))
    layouts = [s.choice(p["row"]) for _ in range(min(s.integer(p["rows"]), most))]
    if all(layout == "open" for layout in layouts):
        layouts[0] = "single_door"
    # drawn only where enabled, so that the objects of configs without inset drawers are kept
    inset = p["inset_drawer_probability"] > 0 and s.chance(p["inset_drawer_probability"])
    rows = _split(
        cav_lo[2], cav_hi[2], [_ROW_WEIGHT[r] * s.uniform((0.8, 1.2)) for r in layouts], t
    )
    for (_, z1), (z0_next, _) in zip(rows[:-1], rows[1:], strict=True):
        P.slab(BODY, (cav_lo[0], cav_lo[1], z1), (cav_hi[0], cav_hi[1], z0_next), "body", "divider")
    y = (cav_lo[1], cav_hi[1])
    for layout, z in zip(layouts, rows, strict=True):
        if layout == "drawer":
            count = min(
                s.integer(p["drawers_per_row"]), max(1, int((y[1] - y[0]) // p["drawer_min_width"]))
            )
            columns = _split(y[0], y[1], np.ones(count), t)
            for (_, y1), (y0_next, _) in zip(columns[:-1], columns[1:], strict=True):
                P.slab(BODY, (cav_lo[0], y1, z[0]), (cav_hi[0], y0_next, z[1]), "body", "divider")
            for column in columns:
                _carcass_drawer(
                    P, p, lo[0], cav_hi[0] - g, column, z, t, ft, min(t, 0.012), inset
                )
            continue
        f_lo, f_hi = _overlay(lo[0], y, z, t, g, ft)
        if layout == "single_door":
            _door(P, p, f_lo, f_hi, s.choice(p["hinge_side"]))
        elif layout == "double_door":
            mid = (f_lo[1] + f_hi[1]) / 2
            _door(P, p, f_lo, np.array([f_hi[0], mid - g / 2, f_hi[2]]), "right")
            _door(P, p, np.array([f_lo[0], mid + g / 2, f_lo[2]]), f_hi, "left")
        elif layout == "flap_door":
            _door(P, p, f_lo, f_hi, s.choice(p["flap_hinge"]), upper="flap_upper")
        elif layout == "sliding_doors":
            _sliding_doors(P, p, f_lo, f_hi, ft)
        _shelves(P, cav_lo, cav_hi, z[0], z[1], s.integer(p["shelves"]), t)


def _sliding_doors(P: Parts, p: Mapping, f_lo, f_hi, ft: float) -> None:
    """Two panels on two tracks, overlapping at the middle, each sliding towards the other side."""
    g, overlap = P.gap, P.s.uniform(p["sliding_overlap"])
    mid = (f_lo[1] + f_hi[1]) / 2
    rear_x, front_x = (f_lo[0] - g - ft, f_hi[0]), (f_lo[0] - 2 * g - 2 * ft, f_lo[0] - g - ft)
    for (x0, x1), (y0, y1), direction, edge in (
        (rear_x, (mid - overlap / 2, f_hi[1]), -1.0, "left"),
        (front_x, (f_lo[1], mid + overlap / 2), 1.0, "right"),
    ):
        lo, hi = np.array([x0, y0, f_lo[2]]), np.array([x1, y1, f_hi[2]])
        key = P.key("sliding_door")
        P.movable(
            key,
            BODY,
            "prismatic",
            direction * _Y,
            (lo + hi) / 2,
            (y1 - y0) - overlap,
            "sliding_door",
            "",
        )
        P.slab(key, lo, hi, "front", "sliding_door")
        P.panel_handle(key, lo, hi, edge, p["handles"])


def microwave(P: Parts, p: Mapping) -> None:
    s, g = P.s, P.gap
    width, depth, height, t, ft, lo, hi, cav_lo, cav_hi = _cabinet(P, p, "feet_height", "feet")
    hinge = s.choice(p["hinge_side"])
    y = [cav_lo[1], cav_hi[1]]
    if s.chance(p["control_panel_probability"]):
        cw = s.uniform(p["control_panel_width"]) * width
        side = 1 if hinge == "right" else 0  # the panel is opposite the hinge: +y for a right hinge
        edge = hi[1] - cw if side else lo[1] + cw
        divider = (edge, edge + t) if side else (edge - t, edge)
        P.slab(
            BODY,
            (cav_lo[0], divider[0], cav_lo[2]),
            (cav_hi[0], divider[1], cav_hi[2]),
            "body",
            "divider",
        )
        y[side] = divider[0] if side else divider[1]
        plate_y = (
            (divider[0] + t / 2 + g / 2, hi[1]) if side else (lo[1], divider[1] - t / 2 - g / 2)
        )
        plate_lo, plate_hi = (
            np.array([lo[0] - g - ft, plate_y[0], lo[2]]),
            np.array([lo[0], plate_y[1], hi[2]]),
        )
        P.slab(BODY, plate_lo, plate_hi, "dark", "control_panel")
        for z in np.linspace(lo[2], hi[2], s.integer(p["buttons"]) + 2)[1:-1]:
            P.slab(
                BODY,
                (plate_lo[0] - 0.004, plate_y[0] + 0.3 * (plate_y[1] - plate_y[0]), z - 0.008),
                (plate_lo[0], plate_y[0] + 0.7 * (plate_y[1] - plate_y[0]), z + 0.008),
                "metal",
                "button",
            )
    f_lo, f_hi = _overlay(lo[0], tuple(y), (cav_lo[2], cav_hi[2]), t, g, ft)
    door = _door(P, p, f_lo, f_hi, hinge)
    if s.chance(p["window_probability"]):
        hinge_y = f_hi[1] if hinge == "left" else f_lo[1]
        free_y = f_lo[1] if hinge == "left" else f_hi[1]
        a, b = hinge_y + np.sign(free_y - hinge_y) * 0.04, free_y - np.sign(free_y - hinge_y) * 0.09
        P.slab(
            door,
            (f_lo[0] - 0.002, min(a, b), f_lo[2] + 0.04),
            (f_lo[0], max(a, b), f_hi[2] - 0.04),
            "dark",
            "window",
        )
    if s.chance(p["turntable_probability"]):
        radius = 0.4 * min(cav_hi[0] - cav_lo[0], y[1] - y[0])
        center = ((cav_lo[0] + cav_hi[0]) / 2, (y[0] + y[1]) / 2, cav_lo[2] + 0.004)
        P.b.cylinder(BODY, center, radius, 0.008, "z", "dark", "turntable")


def refrigerator(P: Parts, p: Mapping) -> None:
    s, g = P.s, P.gap
    width, depth, height, t, ft, lo, hi, cav_lo, cav_hi = _cabinet(P, p, "base_height", "plinth")
    layout, hinge, fraction = (
        s.choice(p["layout"]),
        s.choice(p["hinge_side"]),
        s.uniform(p["freezer_fraction"]),
    )
    y, z = (cav_lo[1], cav_hi[1]), (cav_lo[2], cav_hi[2])
    if layout == "side_by_side":
        right, left = _split(y[0], y[1], (1 - fraction, fraction), t)
        P.slab(BODY, (cav_lo[0], right[1], z[0]), (cav_hi[0], left[0], z[1]), "body", "divider")
        _door(P, p, *_overlay(lo[0], right, z, t, g, ft), "right")
        _door(P, p, *_overlay(lo[0], left, z, t, g, ft), "left")
        _shelves(P, cav_lo, cav_hi, z[0], z[1], s.integer(p["shelves"]), 0.006, "metal")
        return
    if layout == "single":
        _door(P, p, *_overlay(lo[0], y, z, t, g, ft), hinge)
        _shelves(P, cav_lo, cav_hi, z[0], z[1], s.integer(p["shelves"]), 0.006, "metal")
        return
    small_on_top = layout == "top_freezer"
    lower, upper = _split(
        z[0], z[1], (1 - fraction, fraction) if small_on_top else (fraction, 1 - fraction), t
    )
    P.slab(BODY, (cav_lo[0], y[0], lower[1]), (cav_hi[0], y[1], upper[0]), "body", "divider")
    main = lower if small_on_top else upper
    _door(P, p, *_overlay(lo[0], y, main, t, g, ft), hinge)
    _shelves(P, cav_lo, cav_hi, main[0], main[1], s.integer(p["shelves"]), 0.006, "metal")
    small = upper if small_on_top else lower
    if layout == "bottom_drawer":
        _carcass_drawer(P, p, lo[0], cav_hi[0] - g, y, small, t, ft, 0.01)
    else:
        _door(P, p, *_overlay(lo[0], y, small, t, g, ft), hinge)


def trash_can(P: Parts, p: Mapping) -> None:
    s, g = P.s, P.gap
    round_bin = s.choice(p["shape"]) == "round"
    width, height, t, lid_t, overhang = _dims(
        P, p, "width", "height", "wall", "lid_thickness", "lid_overhang"
    )
    depth = width if round_bin else s.uniform(p["depth"])
    z_bottom, z_top = -height / 2, height / 2 - lid_t - g
    if round_bin:
        P.ring(BODY, (0.0, 0.0), width / 2, t, z_bottom + t, z_top, "body")
        P.b.cylinder(BODY, (0.0, 0.0, z_bottom + t / 2), width / 2, t, "z", "body", "bottom")
        inner = (width / 2 - t) * 0.65
        cav_lo, cav_hi = np.array([-inner, -inner, z_bottom + t]), np.array([inner, inner, z_top])
    else:
        lo, hi = (
            np.array([-depth / 2, -width / 2, z_bottom]),
            np.array([depth / 2, width / 2, z_top]),
        )
        cav_lo, cav_hi = P.shell(BODY, lo, hi, t, "body", open_faces=("top",))
    lid_lo = np.array([-depth / 2 - overhang, -width / 2 - overhang, z_top + g])
    lid_hi = np.array([depth / 2 + overhang, width / 2 + overhang, height / 2])
    lid = P.hinged_panel(
        BODY,
        lid_lo,
        lid_hi,
        "back",
        s.uniform(p["lid_upper"]),
        "front",
        outward=_Z,
        label="lid",
        gapart="hinge_lid",
        hinge_depth=s.uniform(p["hinge_depth"]),
        disc=round_bin,
    )
    style = s.choice(p["handles"])
    if style == "edge":
        P.handle(lid, "edge", (lid_lo[0], 0.0, (lid_lo[2] + lid_hi[2]) / 2), _Y, -_X, 0.6 * width)
    else:
        anchor = (lid_lo[0] + 0.25 * (lid_hi[0] - lid_lo[0]), 0.0, lid_hi[2])
        P.handle(lid, style, anchor, _Y, _Z, 0.6 * width)
    if s.chance(p["pedal_probability"]):
        P.slab(
            BODY,
            (-depth / 2 - 0.06, -0.05, z_bottom),
            (-depth / 2, 0.05, z_bottom + 0.03),
            "dark",
            "pedal",
        )
    if s.chance(p["inner_bin_probability"]):
        P.shell(
            BODY,
            cav_lo + (0.01, 0.01, 0.0),
            cav_hi - (0.01, 0.01, 0.03),
            0.004,
            "dark",
            open_faces=("top",),
        )


def dishwasher(P: Parts, p: Mapping) -> None:
    s, g = P.s, P.gap
    width, depth, height, t, ft, lo, hi, cav_lo, cav_hi = _cabinet(
        P, p, "kickplate_height", "plinth"
    )
    f_lo, f_hi = _overlay(
        lo[0], (lo[1] + t / 2, hi[1] - t / 2), (lo[2] + t / 2, hi[2] - t / 2), 0.0, g, ft
    )
    door = P.hinged_panel(BODY, f_lo, f_hi, "bottom", s.uniform(p["door_upper"]), "front")
    handle_hi = f_hi.copy()
    if s.chance(p["control_strip_probability"]):
        handle_hi[2] -= 0.07
        P.slab(
            door,
            (f_lo[0] - 0.003, f_lo[1] + 0.02, handle_hi[2] + 0.01),
            (f_lo[0], f_hi[1] - 0.02, f_hi[2] - 0.01),
            "dark",
            "control_strip",
        )
    P.panel_handle(door, f_lo, handle_hi, "top", p["handles"])
    racks = s.integer(p["racks"])
    for z0, _ in _split(cav_lo[2] + 0.02, cav_hi[2] - 0.02, np.ones(racks), 0.02):
        r_lo = np.array([lo[0] + 0.035, cav_lo[1] + 0.015, z0])
        r_hi = np.array([cav_hi[0] - 0.02, cav_hi[1] - 0.015, z0 + s.uniform(p["rack_height"])])
        _rack(P, p, r_lo, r_hi)


def _rack(P: Parts, p: Mapping, lo, hi) -> None:
    """A wire rack lo..hi sliding out along -x, with a grip on its front rail."""
    w = P.s.uniform(p["wire"])
    origin = np.array([lo[0], (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2])
    key = P.key("rack")
    P.movable(
        key,
        BODY,
        "prismatic",
        -_X,
        origin,
        P.s.uniform(p["rack_extension"]) * (hi[0] - lo[0]),
        "rack",
        "",  # not a GAPartNet part: PartNet-Mobility's own label, as for its trays
    )
    for z in (lo[2], hi[2] - w):  # bottom and top rims
        P.slab(key, (lo[0], lo[1], z), (hi[0], lo[1] + w, z + w), "metal", "rail")
        P.slab(key, (lo[0], hi[1] - w, z), (hi[0], hi[1], z + w), "metal", "rail")
        P.slab(key, (lo[0], lo[1] + w, z), (lo[0] + w, hi[1] - w, z + w), "metal", "rail")
        P.slab(key, (hi[0] - w, lo[1] + w, z), (hi[0], hi[1] - w, z + w), "metal", "rail")
    for x in (lo[0], hi[0] - w):
        for y in (lo[1], hi[1] - w):
            P.slab(key, (x, y, lo[2] + w), (x + w, y + w, hi[2] - w), "metal", "post")
    for y in np.linspace(lo[1], hi[1], 7)[1:-1]:
        P.slab(
            key, (lo[0] + w, y - w / 2, lo[2]), (hi[0] - w, y + w / 2, lo[2] + w), "metal", "wire"
        )
    P.handle(key, "edge", (lo[0], origin[1], hi[2] - w / 2), _Y, -_X, 0.6 * (hi[1] - lo[1]))


def oven(P: Parts, p: Mapping) -> None:
    s, g = P.s, P.gap
    width, depth, height, t, ft, lo, hi, cav_lo, cav_hi = _cabinet(P, p, "feet_height", "feet")
    y = (cav_lo[1], cav_hi[1])
    control = s.uniform(p["control_height"])
    below, band = _split(cav_lo[2], cav_hi[2], (cav_hi[2] - cav_lo[2] - control, control), t)
    P.slab(BODY, (cav_lo[0], y[0], below[1]), (cav_hi[0], y[1], band[0]), "body", "divider")
    plate_lo = np.array([lo[0] - g - ft, lo[1], band[0] - t / 2 + g / 2])
    P.slab(BODY, plate_lo, (lo[0], hi[1], hi[2]), "dark", "control_panel")
    z_knob = (plate_lo[2] + hi[2]) / 2
    for y_knob in np.linspace(lo[1], hi[1], s.integer(p["knobs"]) + 2)[1:-1]:
        P.b.cylinder(BODY, (plate_lo[0] - 0.01, y_knob, z_knob), 0.017, 0.02, "x", "metal", "knob")
    cavity = below
    if s.chance(p["drawer_probability"]):
        fraction = s.uniform(p["cavity_fraction"])
        drawer_z, cavity = _split(below[0], below[1], (1 - fraction, fraction), t)
        P.slab(
            BODY, (cav_lo[0], y[0], drawer_z[1]), (cav_hi[0], y[1], cavity[0]), "body", "divider"
        )
        _carcass_drawer(P, p, lo[0], cav_hi[0] - g, y, drawer_z, t, ft, 0.01)
    f_lo, f_hi = _overlay(lo[0], y, cavity, t, g, ft)
    door = P.hinged_panel(BODY, f_lo, f_hi, "bottom", s.uniform(p["door_upper"]), "front")
    if s.chance(p["window_probability"]):
        P.slab(
            door,
            (f_lo[0] - 0.002, f_lo[1] + 0.08, f_lo[2] + 0.06),
            (f_lo[0], f_hi[1] - 0.08, f_hi[2] - 0.12),
            "dark",
            "window",
        )
    P.panel_handle(door, f_lo, f_hi, "top", p["handles"])
    _tray(P, p, cav_lo, cav_hi, cavity, lo[0])
    if s.chance(p["cooktop_probability"]):
        count = s.integer(p["burners"])
        spots = [(-0.2, -0.25), (-0.2, 0.25), (0.2, -0.25), (0.2, 0.25)][:count]
        for fx, fy in spots:
            P.b.cylinder(
                BODY,
                (fx * depth, fy * width, hi[2] + 0.004),
                0.07 * width / 0.6,
                0.008,
                "z",
                "dark",
                "burner",
            )


def _tray(P: Parts, p: Mapping, cav_lo, cav_hi, cavity, x_front: float) -> None:
    """A baking tray on two side rails inside the oven cavity, sliding out along -x."""
    z = cavity[0] + 0.35 * (cavity[1] - cavity[0])
    for y0, y1 in ((cav_lo[1], cav_lo[1] + 0.015), (cav_hi[1] - 0.015, cav_hi[1])):
        P.slab(BODY, (x_front + 0.03, y0, z - 0.008), (cav_hi[0], y1, z), "metal", "rail")
    lo = np.array([x_front + 0.035, cav_lo[1] + 0.005, z])
    hi = np.array([cav_hi[0] - 0.02, cav_hi[1] - 0.005, z + 0.008])
    key = P.key("tray")
    origin = np.array([lo[0], (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2])
    P.movable(
        key,
        BODY,
        "prismatic",
        -_X,
        origin,
        P.s.uniform(p["tray_extension"]) * (hi[0] - lo[0]),
        "tray",
        "",  # not a GAPartNet part (GAPartNet's movable fronts: doors, drawers, lids)
    )
    P.slab(key, lo, hi, "metal", "tray")
    P.handle(key, "edge", (lo[0], origin[1], hi[2]), _Y, -_X, 0.6 * (hi[1] - lo[1]))


def door(P: Parts, p: Mapping) -> None:
    s, g = P.s, P.gap
    leaf_w, leaf_h, leaf_t, fw, fd, floor_gap = _dims(
        P, p, "width", "height", "thickness", "frame_width", "frame_depth", "floor_gap"
    )
    total = floor_gap + leaf_h + g + fw
    z_floor, z_top, y_in = -total / 2, total / 2, leaf_w / 2 + g
    for sign in (-1, 1):
        y0, y1 = sorted((sign * y_in, sign * (y_in + fw)))
        P.slab(BODY, (-fd / 2, y0, z_floor), (fd / 2, y1, z_top), "body", "jamb")
    P.slab(BODY, (-fd / 2, -y_in, z_top - fw), (fd / 2, y_in, z_top), "body", "head")
    if s.chance(p["wall_probability"]):
        wall = s.uniform(p["wall_width"])
        for sign in (-1, 1):
            y0, y1 = sorted((sign * (y_in + fw), sign * (y_in + fw + wall)))
            P.slab(BODY, (-0.45 * fd, y0, z_floor), (0.45 * fd, y1, z_top), "front", "wall")
    outward = -_X if s.choice(p["swing"]) == "pull" else _X
    hinge = s.choice(p["hinge_side"])
    lo = np.array([-leaf_t / 2, -leaf_w / 2, z_floor + floor_gap])
    hi = np.array([leaf_t / 2, leaf_w / 2, z_floor + floor_gap + leaf_h])
    leaf = P.hinged_panel(
        BODY,
        lo,
        hi,
        hinge,
        s.uniform(p["door_upper"]),
        "front",
        outward=outward,
        hinge_depth=s.uniform(p["hinge_depth"]),
    )
    style = s.choice(p["handles"])
    lever_upper = s.uniform(p["lever_upper"]) if s.chance(p["lever_joint_probability"]) else None
    free_side = -1.0 if hinge == "left" else 1.0
    anchor_yz = (
        free_side * (leaf_w / 2 - s.uniform(p["handle_inset"])),
        z_floor + s.uniform(p["handle_height"]),
    )
    faces = [-1.0, 1.0] if s.chance(p["both_sides_probability"]) else [-1.0]
    for face in faces:
        anchor = (face * leaf_t / 2, *anchor_yz)
        if style == "lever":
            P.lever(leaf, anchor, -free_side * _Y, face * _X, lever_upper)
        else:
            P.handle(leaf, style, anchor, _Z, face * _X, 0.4)


def table(P: Parts, p: Mapping) -> None:
    s, g = P.s, P.gap
    width, depth, height, top_t, over, leg, apron, apron_h, ft = _dims(
        P,
        p,
        "width",
        "depth",
        "height",
        "top_thickness",
        "overhang",
        "leg",
        "apron",
        "apron_height",
        "front_thickness",
    )
    z_under, z_floor = height / 2 - top_t, -height / 2
    P.slab(
        BODY, (-depth / 2, -width / 2, z_under), (depth / 2, width / 2, height / 2), "body", "top"
    )
    x_legs, y_legs = (-depth / 2 + over, depth / 2 - over), (-width / 2 + over, width / 2 - over)
    round_legs = s.choice(p["leg_shape"]) == "round"
    for x in (x_legs[0] + leg / 2, x_legs[1] - leg / 2):
        for y in (y_legs[0] + leg / 2, y_legs[1] - leg / 2):
            center = (x, y, (z_floor + z_under) / 2)
            if round_legs:
                P.b.cylinder(BODY, center, leg / 2, z_under - z_floor, "z", "body", "leg")
            else:
                P.b.box(BODY, center, (leg, leg, z_under - z_floor), "body", "leg")
    z_apron = z_under - apron_h
    xi, yi = (x_legs[0] + leg, x_legs[1] - leg), (y_legs[0] + leg, y_legs[1] - leg)
    for y0, y1 in ((y_legs[0], y_legs[0] + apron), (y_legs[1] - apron, y_legs[1])):
        P.slab(BODY, (xi[0], y0, z_apron), (xi[1], y1, z_under), "body", "apron")
    P.slab(BODY, (x_legs[1] - apron, yi[0], z_apron), (x_legs[1], yi[1], z_under), "body", "apron")
    rail = 0.02
    drawer_depth = min(
        s.uniform(p["drawer_depth"]) * (x_legs[1] - x_legs[0]),
        x_legs[1] - x_legs[0] - 2 * apron - 0.04,
    )
    x_back = x_legs[0] + drawer_depth
    P.slab(
        BODY,
        (x_legs[0], yi[0], z_apron),
        (x_back + apron, yi[1], z_apron + rail),
        "body",
        "drawer_bed",
    )
    P.slab(
        BODY,
        (x_back, yi[0], z_apron + rail),
        (x_back + apron, yi[1], z_under),
        "body",
        "drawer_back",
    )
    count = min(s.integer(p["drawers"]), max(1, int((yi[1] - yi[0]) // 0.25)))
    columns = _split(yi[0], yi[1], np.ones(count), apron)
    for (_, y1), (y0_next, _) in zip(columns[:-1], columns[1:], strict=True):
        P.slab(BODY, (x_legs[0], y1, z_apron + rail), (x_back, y0_next, z_under), "body", "divider")
    for y0, y1 in columns:
        f_lo = np.array([x_legs[0], y0 + g, z_apron + rail + g])
        f_hi = np.array([x_legs[0] + ft, y1 - g, z_under - g])
        _drawer(P, p, f_lo, f_hi, f_lo, (x_back - g, f_hi[1], f_hi[2]), 0.01)
    if s.chance(p["shelf_probability"]):
        P.slab(
            BODY, (xi[0], yi[0], z_floor + 0.12), (xi[1], yi[1], z_floor + 0.14), "body", "shelf"
        )


BUILDERS: dict[str, Callable[[Parts, Mapping], None]] = {
    "microwave": microwave,
    "refrigerator": refrigerator,
    "storage_furniture": storage_furniture,
    "trash_can": trash_can,
    "dishwasher": dishwasher,
    "door": door,
    "oven": oven,
    "table": table,
}

#: semantics.txt label of each category's body link
BODY_LABELS = {
    "microwave": "frame",
    "refrigerator": "body",
    "storage_furniture": "furniture_body",
    "trash_can": "container",
    "dishwasher": "body",
    "door": "door_frame",
    "oven": "body",
    "table": "table_body",
}
