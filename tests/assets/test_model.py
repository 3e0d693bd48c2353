"""ObjectModel: JSON round trip, part numbering, lookups."""

from __future__ import annotations

import json

import pytest

from vitacman.assets import HoldablePart, MovablePart, ObjectModel


def model(**changes):
    parts = (
        MovablePart(
            1,
            "joint_0",
            "revolute",
            ["link_0", "link_3"],
            [0, 0, -1],
            [-0.3, 0.7, -0.5],
            0.0,
            1.6,
            "hinge_door",
        ),
        MovablePart(
            2,
            "joint_1",
            "prismatic",
            ("link_1",),
            (-1, 0, 0),
            (0.1, 0, 0.2),
            -0.4,
            0.0,
            "slider_drawer",
            parent_part=1,
        ),
    )
    fields = dict(
        object_id="o",
        category="storage_furniture",
        source="procedural",
        urdf_path="/x/o/mobility.urdf",
        root_link="base",
        movable_parts=parts,
        holdable_parts=(HoldablePart(["link_3"], 1, "line_fixed_handle"),),
        handles_annotated=True,
    )
    return ObjectModel(**{**fields, **changes})


def test_json_round_trip_is_exact():
    m = model()
    text = m.to_json()
    assert ObjectModel.from_json(text) == m
    assert ObjectModel.from_dict(json.loads(text)).to_json() == text
    assert json.loads(text)["movable_parts"][0]["axis"] == [0.0, 0.0, -1.0]


def test_sequences_become_tuples_and_lookups():
    m = model()
    assert m.part(1).links == ("link_0", "link_3") and m.part(1).link == "link_0"
    assert m.part(2).axis == (-1.0, 0.0, 0.0)
    assert m.joint_types == ("revolute", "prismatic")
    assert m.handles_of(1) == m.holdable_parts and m.handles_of(2) == ()
    assert str(m.folder) == "/x/o"
    with pytest.raises(KeyError):
        m.part(3)


def test_invalid_models():
    with pytest.raises(ValueError, match="source"):
        model(source="shapenet")
    with pytest.raises(ValueError, match="1..K"):
        model(movable_parts=model().movable_parts[1:])
