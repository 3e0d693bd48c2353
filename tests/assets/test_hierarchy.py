"""Handles and classes from PartNet's own part hierarchy, checked against GAPartNet on 45780."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vitacman.assets import load_object
from vitacman.assets.hierarchy import gapartnet_class, read_handle_meshes, split_off_handles
from vitacman.assets.urdf import read_urdf

from .helpers import copy_text_files, partnet_dir

GAPARTNET = {"mobility_annotation_gapartnet.urdf", "link_annotation_gapartnet.json",
             "semantics_gapartnet.txt"}
PUBLIC = partnet_dir().parent / "partnet_mobility_public"


@pytest.fixture
def plain_folder(fixture_folder, tmp_path) -> Path:
    """45780 without its GAPartNet files: PartNet's hierarchy is all that names the handles."""
    return copy_text_files(fixture_folder, tmp_path / "45780", skip=GAPARTNET)


def test_classes_from_partnet_labels():
    assert gapartnet_class("rotation_door", "revolute") == "hinge_door"
    assert gapartnet_class("door", "revolute") == "hinge_door"
    assert gapartnet_class("door", "prismatic") == "door"  # a sliding door is not a GAPartNet front
    assert gapartnet_class("drawer", "prismatic") == "slider_drawer"
    assert gapartnet_class("rotation_lid", "revolute") == "hinge_lid"
    assert gapartnet_class("lid", "prismatic") == "slider_lid"
    for label in ("knob", "button", "rotation_tray", "shelf"):
        assert gapartnet_class(label, "revolute") == label


def test_handle_meshes_of_45780(fixture_folder):
    # mobility_v2.json: link_0 holds handle part 12, link_1 handle part 10 (result.json's objs)
    assert read_handle_meshes(fixture_folder) == {"link_0": {12: {"original-48"}},
                                                  "link_1": {10: {"original-61"}}}


def test_split_moves_only_the_handle_meshes(fixture_folder):
    urdf = read_urdf(fixture_folder / "mobility.urdf")
    derived, owner = split_off_handles(urdf, read_handle_meshes(fixture_folder), fixture_folder)
    assert owner == {"link_0_handle_12": "link_0", "link_1_handle_10": "link_1"}
    before = {link.name: link for link in urdf.links}
    after = {link.name: link for link in derived.links}
    for handle, link in owner.items():
        moved = {Path(r.filename).name for r in after[handle].visuals + after[handle].collisions}
        assert moved == {f"original-{48 if link == 'link_0' else 61}.obj"}
        kept = len(before[link].visuals) + len(before[link].collisions)
        assert kept == (len(after[link].visuals) + len(after[link].collisions)
                        + len(after[handle].visuals) + len(after[handle].collisions))
    assert all(Path(r.filename).is_absolute() for link in derived.links for r in link.visuals)
    fixed = {j.child: j for j in derived.joints if j.child in owner}
    assert {c: (j.type, j.parent) for c, j in fixed.items()} == {
        c: ("fixed", p) for c, p in owner.items()}


def test_derived_model_matches_gapartnet(plain_folder, fixture_folder, tmp_path):
    gap = load_object(fixture_folder)
    derived = load_object(plain_folder, derived_dir=tmp_path / "derived")
    assert derived.handle_source == "partnet_hierarchy" and derived.handles_annotated
    assert Path(derived.urdf_path).is_relative_to(tmp_path / "derived")
    assert derived.folder == plain_folder  # the object's own folder, not the derived one
    assert [p.semantic for p in derived.movable_parts] == [p.semantic for p in gap.movable_parts]
    assert [(h.part_id, len(h.links)) for h in derived.holdable_parts] == [
        (h.part_id, len(h.links)) for h in gap.holdable_parts]
    for a, b in zip(derived.movable_parts, gap.movable_parts, strict=True):
        assert len(a.links) == len(b.links) == 2  # the door and its handle
        np.testing.assert_allclose(a.axis, b.axis)
        np.testing.assert_allclose(a.origin, b.origin)
    again = load_object(plain_folder, derived_dir=tmp_path / "derived")
    assert again == derived  # the derived URDF is reused, unchanged


def test_derived_handles_render_as_gapartnet_handles(renderer, plain_folder, fixture_folder,
                                                     tmp_path):
    """Per view, the holdable and movable masks of the derived model equal GAPartNet's."""
    sim = renderer
    settings = sim.RenderSettings(width=160, height=120)
    sim.configure_renderer(settings)
    scenes = [sim.ArticulatedScene(m, settings) for m in (
        load_object(fixture_folder), load_object(plain_folder, derived_dir=tmp_path / "d"))]
    rng = np.random.default_rng(7)
    cameras = sim.sample_cameras(scenes[0].bounds(), 3, rng, sim.CameraSampling())
    handle_pixels = 0
    for i, T in enumerate(cameras):
        qpos = np.array([0.3 + 0.3 * i, 0.9 - 0.3 * i])
        images = []
        for scene in scenes:
            scene.set_qpos(qpos)
            images.append(scene.part_images(scene.render(T)["entity"]))
        (m_gap, h_gap), (m_ours, h_ours) = images
        np.testing.assert_array_equal(h_ours, h_gap)
        np.testing.assert_array_equal(m_ours, m_gap)
        handle_pixels += int((h_gap > 0).sum())
    assert handle_pixels > 20  # the views do see the handles


@pytest.mark.skipif(not PUBLIC.is_dir(), reason=f"{PUBLIC} not found")
@pytest.mark.parametrize("object_id, handles", [("7221", {1: 1}), ("11622", {1: 1}),
                                                ("8867", {1: 1})])
def test_public_objects(object_id, handles, tmp_path):
    """A microwave and a dishwasher door with a handle part; a door whose lever PartNet labels
    a door hinged on the door (GAPartNet's hinge_handle)."""
    model = load_object(PUBLIC / object_id, derived_dir=tmp_path)
    counts: dict[int, int] = {}
    for h in model.holdable_parts:
        counts[h.part_id] = counts.get(h.part_id, 0) + 1
    assert counts == handles
    assert model.part(1).semantic == "hinge_door"


@pytest.mark.skipif(not PUBLIC.is_dir(), reason=f"{PUBLIC} not found")
def test_frozen_and_missing_links_one_line(tmp_path):
    with pytest.warns(UserWarning) as caught:
        missing = load_object(PUBLIC / "8877", derived_dir=tmp_path)
    assert len(caught) == 1 and "link_2 (hinge rotation_door in semantics) is not in the URDF" \
        in str(caught[0].message)
    assert len(missing.movable_parts) == 1
    with pytest.warns(UserWarning) as caught:
        frozen = load_object(PUBLIC / "9168", derived_dir=tmp_path)
    assert len(caught) == 1 and "link_0 (hinge rotation_door in semantics) has a fixed joint: " \
        "static" in str(caught[0].message)
    assert [p.link for p in frozen.movable_parts] == ["link_1"]
    with pytest.warns(UserWarning) as caught:  # 9 continuous knob joints, one line
        oven = load_object(PUBLIC / "101924", derived_dir=tmp_path)
    assert len(caught) == 1 and str(caught[0].message).count("joint_") == 9
    assert {p.semantic for p in oven.movable_parts} == {"hinge_door", "knob"}
    meta = json.loads((PUBLIC / "100015" / "meta.json").read_text())
    assert meta["model_cat"] == "KitchenPot"
    pot = load_object(PUBLIC / "100015", derived_dir=tmp_path, extra_categories=True)
    assert pot.extra and pot.category == "kitchen_pot"
    assert [p.semantic for p in pot.movable_parts] == ["slider_lid"]
