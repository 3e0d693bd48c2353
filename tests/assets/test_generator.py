"""The generator's output: deterministic, diverse, realistically sized, within its config."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from vitacman.assets import CATEGORIES
from vitacman.assets.kinematics import rest_link_poses
from vitacman.assets.procedural import build_object, object_seed

from .helpers import make_object

SAMPLES = 30


def files(folder):
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_same_seed_same_bytes_other_seed_other_object(generator_ranges, tmp_path):
    for category in CATEGORIES:
        _, a = make_object(generator_ranges, category, 5, tmp_path / "a" / category, seed=11)
        _, b = make_object(generator_ranges, category, 5, tmp_path / "b" / category, seed=11)
        _, c = make_object(generator_ranges, category, 5, tmp_path / "c" / category, seed=12)
        assert files(a) == files(b)
        assert files(a)[next(iter(files(a)))]  # non-empty
        assert (a / "mobility.urdf").read_bytes() != (c / "mobility.urdf").read_bytes()


@pytest.fixture(scope="module")
def samples(generator_ranges):
    """category -> SAMPLES ObjectSpecs (built, not written)."""
    return {
        c: [
            build_object(
                c, f"{c}_{i}", object_seed(3, c, i), generator_ranges[c], generator_ranges["common"]
            )
            for i in range(SAMPLES)
        ]
        for c in CATEGORIES
    }


def movable(spec):
    return [j for j in spec.annotated.joints if j.type != "fixed"]


def part_counts(specs, exclude=("hinge_handle",)):
    """Number of movable parts of each object, door levers aside."""
    out = set()
    for spec in specs:
        parts = {p.link: p.category for p in spec.parts.values()}
        out.add(sum(parts.get(j.child) not in exclude for j in movable(spec)))
    return out


def extents(spec):
    """(3,) extents of the whole object at rest, from its meshes."""
    poses = rest_link_poses(spec.annotated)
    vertices = np.vstack(
        [
            piece.primitive.mesh()[0] @ poses[link][:3, :3].T + poses[link][:3, 3]
            for link, pieces in spec.pieces.items()
            for piece in pieces
        ]
    )
    return vertices.max(axis=0) - vertices.min(axis=0)


def hinge_sides(specs):
    """+1 / -1: the side (y) of the hinge line relative to the door's centre, for side hinges."""
    sides = set()
    for spec in specs:
        for joint in movable(spec):
            part = spec.parts.get(joint.child)
            if part and part.category == "hinge_door" and abs(joint.axis[2]) == 1:
                sides.add(np.sign(joint.xyz[1] - np.mean([c[1] for c in part.bbox])))
    return sides


def test_part_layouts_vary_as_configured(samples):
    assert part_counts(samples["microwave"]) == {1}
    assert part_counts(samples["refrigerator"]) == {1, 2}
    assert part_counts(samples["trash_can"]) == {1}
    assert part_counts(samples["dishwasher"]) == {2, 3}  # a door and one or two racks
    assert part_counts(samples["door"]) == {1}
    assert part_counts(samples["oven"]) == {2, 3}  # a door, a tray, maybe a drawer
    assert part_counts(samples["table"]) == {1, 2, 3}
    storage = part_counts(samples["storage_furniture"])
    assert min(storage) == 1 and max(storage) >= 6
    kinds = Counter(j.type for s in samples["storage_furniture"] for j in movable(s))
    assert kinds["revolute"] > 5 and kinds["prismatic"] > 5
    sideways = [j for s in samples["storage_furniture"] for j in movable(s) if abs(j.axis[1]) == 1]
    assert sideways  # sliding doors
    fridge = Counter(j.type for s in samples["refrigerator"] for j in movable(s))
    assert fridge["prismatic"] > 0  # freezer drawers


def test_hinges_handles_shapes_and_axis_conventions_vary(samples):
    for category in ("microwave", "refrigerator", "storage_furniture", "door"):
        assert hinge_sides(samples[category]) == {-1.0, 1.0}, category
    handles = Counter(
        p.category for specs in samples.values() for s in specs for p in s.parts.values()
    )
    assert {"line_fixed_handle", "round_fixed_handle", "hinge_handle"} <= set(handles)
    assert {"hinge_door", "slider_drawer", "hinge_lid"} <= set(handles)
    lids = {s.pieces["link_1"][0].primitive.kind for s in samples["trash_can"]}
    assert lids == {"box", "cylinder"}
    joints = [j for specs in samples.values() for s in specs for j in movable(s)]
    flipped = sum(j.lower < 0 for j in joints)
    assert 0.3 < flipped / len(joints) < 0.7  # flip_axis_probability = 0.5
    swings = {
        np.sign(p.bbox[0][0] - p.bbox[4][0])
        for s in samples["door"]
        for p in s.parts.values()
        if p.category == "hinge_door"
    }
    assert swings == {-1.0, 1.0}  # pulled and pushed doors


# config keys bounding the object's extent along x (depth), y (width), z (height)
EXTENT_KEYS = {
    "microwave": ("depth", "width", "height"),
    "refrigerator": ("depth", "width", "height"),
    "storage_furniture": ("depth", "width", "height"),
    "trash_can": (None, "width", "height"),
    "dishwasher": ("depth", "width", "height"),
    "door": ("frame_depth", "width", "height"),
    "oven": ("depth", "width", "height"),
    "table": ("depth", "width", "height"),
}


@pytest.mark.parametrize("category", CATEGORIES)
def test_sizes_are_realistic_and_within_the_configured_ranges(samples, generator_ranges, category):
    ranges = generator_ranges[category]
    sizes = np.array([extents(s) for s in samples[category]])
    for axis, key in enumerate(EXTENT_KEYS[category]):
        if key is None:
            continue
        low, high = ranges[key]
        # handles, plates and frames may add up to 0.3 m (a door's frame and walls: more)
        slack = 1.5 if (category, key) == ("door", "width") else 0.3
        assert sizes[:, axis].min() >= low - 1e-6, (category, key)
        assert sizes[:, axis].max() <= high + slack, (category, key)
        assert np.ptp(sizes[:, axis]) > 0.2 * (high - low), (category, key)  # actually varies
    assert sizes.max() < 3.0 and sizes.max(axis=1).min() > 0.2  # metres: no doll houses


def test_ranges_are_read_from_the_config(generator_ranges):
    ranges = {**generator_ranges, "table": {**generator_ranges["table"], "width": [2.5, 2.5]}}
    spec = build_object("table", "t", object_seed(0, "table", 0), ranges["table"], ranges["common"])
    assert extents(spec)[1] == pytest.approx(2.5)
    with pytest.raises(ValueError, match="unknown category 'chair'"):
        build_object("chair", "c", object_seed(0, "table", 0), {}, ranges["common"])
