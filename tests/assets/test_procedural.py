"""Procedural objects: every category writes, reads back, loads and moves in SAPIEN correctly."""

from __future__ import annotations

import json

import numpy as np
import pytest
from omegaconf import OmegaConf

from vitacman.assets import CATEGORIES, load_object
from vitacman.assets.kinematics import rest_link_poses
from vitacman.assets.urdf import read_urdf
from vitacman.config import compose
from vitacman.geometry import joint_transform

from .conftest import OBJECTS_PER_CATEGORY
from .helpers import SapienObject, copy_text_files, make_object, obj_vertices, open_amount

CASES = [f"{c}_{i:04d}" for c in CATEGORIES for i in range(OBJECTS_PER_CATEGORY)]


@pytest.fixture(params=CASES)
def case(request, generated):
    spec, folder = next((s, f) for s, f in generated if f.name == request.param)
    return spec, folder, load_object(folder)


def descendants(model, part):
    """Links that move when `part` opens: its own and those of the parts mounted on it."""
    links = set(part.links)
    for other in model.movable_parts:
        if other.parent_part == part.part_id:
            links |= descendants(model, other)
    return links


def link_meshes(folder, urdf):
    """link name -> [(V, 3) vertices in the object frame at rest], from the OBJ files."""
    poses = rest_link_poses(urdf)
    return {
        link.name: [
            obj_vertices(folder / m.filename) @ poses[link.name][:3, :3].T + poses[link.name][:3, 3]
            for m in link.visuals
        ]
        for link in urdf.links
    }


def test_reads_back_what_was_written(case):
    spec, folder, model = case
    assert (model.object_id, model.category, model.source) == (
        folder.name,
        spec.category,
        "procedural",
    )
    assert model.handles_annotated and model.root_link == "base"
    written = {j.name: j for j in spec.annotated.joints}
    assert all(j.rpy == (0.0, 0.0, 0.0) for j in written.values())  # joint frames = object frame
    movable = [j for j in spec.annotated.joints if j.type != "fixed"]
    assert [p.joint_name for p in model.movable_parts] == [j.name for j in movable]
    for part in model.movable_parts:
        joint = written[part.joint_name]
        assert (part.joint_type, part.link) == (joint.type, joint.child)
        np.testing.assert_allclose(part.axis, joint.axis, atol=1e-12)
        assert (part.lower, part.upper) == pytest.approx((joint.lower, joint.upper), abs=1e-6)
        assert part.lower <= 0.0 <= part.upper and part.upper - part.lower > 0.05


def test_handles_belong_to_the_part_they_are_mounted_on(case):
    spec, _, model = case
    assert sorted(h.links[0] for h in model.holdable_parts) == sorted(spec.handle_parent)
    for handle in model.holdable_parts:
        mounted_on = spec.handle_parent[handle.links[0]]
        assert model.part(handle.part_id).link == mounted_on
        assert handle.semantic in ("line_fixed_handle", "round_fixed_handle", "hinge_handle")
    for part in model.movable_parts:
        if part.semantic != "hinge_handle":  # a door lever is itself the handle of its door
            assert model.handles_of(part.part_id), f"part {part.part_id} has no handle"


def test_loads_in_sapien_with_its_limits_axes_and_motion(case):
    _, folder, model = case
    sim = SapienObject(model.urdf_path)
    limits, axes, rest = sim.limits(), sim.joint_axes(), sim.link_poses()
    assert sorted(limits) == sorted(p.joint_name for p in model.movable_parts)
    for part in model.movable_parts:
        assert limits[part.joint_name] == pytest.approx((part.lower, part.upper), abs=1e-6)
        np.testing.assert_allclose(axes[part.joint_name][0], part.axis, atol=1e-5)
        np.testing.assert_allclose(axes[part.joint_name][1], part.origin, atol=1e-5)
        q = open_amount(part.lower, part.upper)
        sim.set_qpos({part.joint_name: q})
        opened = sim.link_poses()
        moved = {n for n in rest if not np.allclose(opened[n], rest[n], atol=1e-6)}
        assert moved == descendants(model, part)
        assert {h.links[0] for h in model.handles_of(part.part_id)} <= moved
        T = joint_transform(
            part.joint_type, np.array(part.axis), np.array(part.origin), np.array(q)
        )
        for name in moved:
            np.testing.assert_allclose(opened[name], T @ rest[name], atol=1e-5, err_msg=name)


def test_opening_moves_each_part_outwards(case):
    """The GAPartNet box's outward face (corners 0-3) leads: opening a little moves the part
    along its outward normal, away from the body (a sign error in an axis would pull it in)."""
    _, folder, model = case
    boxes = {
        e["link_name"]: np.array(e["bbox"])
        for e in json.loads((folder / "link_annotation_gapartnet.json").read_text())
        if e["is_gapart"]
    }
    checked = 0
    for part in model.movable_parts:
        if part.semantic in ("hinge_handle", "sliding_door"):  # levers turn down, slides sideways
            continue
        step = 0.05 * np.sign(open_amount(part.lower, part.upper))
        T = joint_transform(
            part.joint_type, np.array(part.axis), np.array(part.origin), np.array(step)
        )
        if part.semantic in ("rack", "tray"):  # not GAParts (no box): they slide out of the front
            assert part.link not in boxes and part.joint_type == "prismatic"
            assert T[0, 3] < 0, part  # the object's front faces -x
            checked += 1
            continue
        box = boxes[part.link]
        outward = box[:4].mean(axis=0) - box[4:].mean(axis=0)
        centre = box.mean(axis=0)
        assert (T[:3, :3] @ centre + T[:3, 3] - centre) @ outward > 0, part
        checked += 1
    assert checked or all(p.semantic == "sliding_door" for p in model.movable_parts)


def test_annotations_match_the_meshes(case):
    spec, folder, model = case
    urdf = read_urdf(model.urdf_path)
    meshes = link_meshes(folder, urdf)
    entries = json.loads((folder / "link_annotation_gapartnet.json").read_text())
    assert [e["link_name"] for e in entries] == [link.name for link in urdf.links[1:]]
    for entry in entries:
        if entry["is_gapart"]:
            vertices = np.vstack(meshes[entry["link_name"]])
            box = np.array(entry["bbox"])
            np.testing.assert_allclose(box.min(axis=0), vertices.min(axis=0), atol=2e-6)
            np.testing.assert_allclose(box.max(axis=0), vertices.max(axis=0), atol=2e-6)
    semantics = [
        line.split() for line in (folder / "semantics_gapartnet.txt").read_text().splitlines()
    ]
    assert [row[0] for row in semantics] == [link.name for link in urdf.links[1:]]
    kinds = {row[0]: row[1] for row in semantics}
    for part in model.movable_parts:
        assert kinds[part.link] == {"revolute": "hinge", "prismatic": "slider"}[part.joint_type]


def test_nothing_interpenetrates_at_rest(case):
    """Boxes of different rigid groups (the body, each part) may touch but not overlap."""
    _, folder, model = case
    pairs = clashing_boxes(folder, model)
    assert not pairs, pairs[:5]


def clashing_boxes(folder, model) -> list[tuple[str, str]]:
    """Pairs of visual boxes of different rigid groups (the body, each part) that overlap."""
    urdf = read_urdf(model.urdf_path)
    group = {link.name: 0 for link in urdf.links}
    for part in model.movable_parts:
        group.update(dict.fromkeys(part.links, part.part_id))
    boxes, owners, names = [], [], []
    for link in urdf.links:
        for ref, v in zip(link.visuals, link_meshes(folder, urdf)[link.name], strict=True):
            boxes.append((v.min(axis=0), v.max(axis=0)))
            owners.append(group[link.name])
            names.append(f"{link.name}:{ref.name}")
    lo, hi = (np.array(b) for b in zip(*boxes, strict=True))
    overlap = np.minimum(hi[:, None], hi[None]) - np.maximum(lo[:, None], lo[None])
    owners = np.array(owners)
    clash = (overlap > 1e-5).all(axis=-1) & (owners[:, None] != owners[None])
    return [(names[i], names[j]) for i, j in zip(*np.nonzero(np.triu(clash)), strict=True)]


def test_the_partnet_mobility_form_has_the_same_joints(case, tmp_path):
    """mobility.urdf alone (handles merged into their parts) loads with the same joints."""
    _, folder, model = case
    gapartnet = {
        "mobility_annotation_gapartnet.urdf",
        "link_annotation_gapartnet.json",
        "semantics_gapartnet.txt",
    }
    plain = load_object(copy_text_files(folder, tmp_path / folder.name, skip=gapartnet))
    assert not plain.handles_annotated and plain.holdable_parts == ()
    assert [p.joint_name for p in plain.movable_parts] == [
        p.joint_name for p in model.movable_parts
    ]
    for a, b in zip(plain.movable_parts, model.movable_parts, strict=True):
        np.testing.assert_allclose(a.axis, b.axis)
        np.testing.assert_allclose(a.origin, b.origin)
        assert (a.lower, a.upper, a.link) == (b.lower, b.upper, b.link)
    # the merged handles sit where the separate ones do
    merged = link_meshes(plain.folder, read_urdf(plain.urdf_path))
    split = link_meshes(folder, read_urdf(model.urdf_path))
    for a, b in zip(plain.movable_parts, model.movable_parts, strict=True):
        ours = np.vstack(merged[a.link])
        theirs = np.vstack([v for link in b.links for v in split[link]])
        np.testing.assert_allclose(np.sort(ours, axis=0), np.sort(theirs, axis=0), atol=2e-6)
    SapienObject(plain.urdf_path)


def test_sliding_doors_slide_across_the_front_not_off_it(generator_ranges, tmp_path):
    """Fully open, a sliding door still lies within the body's width (behind its twin)."""
    ranges = {**generator_ranges}
    ranges["storage_furniture"] = {**ranges["storage_furniture"], "row": {"sliding_doors": 1}}
    for index in range(3):
        _, folder = make_object(ranges, "storage_furniture", index, tmp_path / f"s{index}")
        model = load_object(folder)
        urdf = read_urdf(model.urdf_path)
        meshes = link_meshes(folder, urdf)
        body = np.vstack(meshes[urdf.joints[0].child])
        assert {p.semantic for p in model.movable_parts} == {"sliding_door"}
        for part in model.movable_parts:
            q = open_amount(part.lower, part.upper)
            T = joint_transform(
                "prismatic", np.array(part.axis), np.array(part.origin), np.array(q)
            )
            y = (np.vstack(meshes[part.link]) + T[:3, 3])[:, 1]
            assert body[:, 1].min() - 1e-6 <= y.min() and y.max() <= body[:, 1].max() + 1e-6


@pytest.fixture(scope="module")
def render_ready():
    """SAPIEN with a render system (the project's lavapipe where there is no GPU), or skip."""
    import sapien

    from vitacman.sim.vulkan import use_project_vulkan_driver

    use_project_vulkan_driver()
    try:
        sapien.render.RenderSystem()
    except RuntimeError as err:
        pytest.skip(f"no Vulkan device for SAPIEN's renderer: {err}")


def test_loads_with_its_visuals_and_colours(generated, render_ready):
    """With a renderer, SAPIEN reads every OBJ and its MTL colour: one render shape per visual."""
    import sapien

    for _, folder in generated[::OBJECTS_PER_CATEGORY]:
        model = load_object(folder)
        colours, name = {}, None
        for line in (folder / "textured_objs/materials.mtl").read_text().splitlines():
            if line.startswith("newmtl"):
                name = line.split()[1]
            elif line.startswith("Kd"):
                colours[name] = [float(v) for v in line.split()[1:]]
        scene = sapien.Scene()
        loader = scene.create_urdf_loader()
        loader.fix_root_link = True
        links = {link.name: link for link in loader.load(model.urdf_path).links}
        for link in read_urdf(model.urdf_path).links:
            body = links[link.name].entity.find_component_by_type(sapien.render.RenderBodyComponent)
            shapes = body.render_shapes if body else []
            assert len(shapes) == len(link.visuals), link.name
            for shape, ref in zip(shapes, link.visuals, strict=True):
                text = (folder / ref.filename).read_text()
                material = next(
                    line.split()[1] for line in text.splitlines() if line.startswith("usemtl")
                )
                (part,) = shape.parts
                np.testing.assert_allclose(
                    part.material.base_color[:3], colours[material], atol=1e-4
                )
                assert len(part.triangles) == text.count("\nf ")
                obj = np.unique(np.round(obj_vertices(folder / ref.filename), 5), axis=0)
                ours = np.unique(np.round(part.vertices.astype(float), 5), axis=0)
                np.testing.assert_allclose(ours, obj, atol=1e-5)


@pytest.mark.parametrize("hinge", ["bottom", "top"])
def test_flap_doors_turn_about_a_horizontal_edge_with_the_handle_opposite(
    generator_ranges, tmp_path, hinge
):
    """assets/storage_furniture=varied's flap doors: a drop-front (bottom hinge) or lift-up
    (top hinge) door turns about a horizontal axis along its hinge edge, opens outwards (-x,
    and down or up), and carries its handle near the other edge."""
    varied = compose("assets", ["assets/storage_furniture=varied"]).assets.generator
    assert generator_ranges["storage_furniture"]["row"]["flap_door"] == 0  # default objects kept
    assert varied.storage_furniture.row.flap_door > 0
    ranges = {**generator_ranges}
    ranges["storage_furniture"] = {
        **ranges["storage_furniture"], "row": {"flap_door": 1}, "flap_hinge": {hinge: 1}
    }
    for index in range(3):
        _, folder = make_object(ranges, "storage_furniture", index, tmp_path / f"f{index}")
        model = load_object(folder)
        meshes = link_meshes(folder, read_urdf(model.urdf_path))
        assert {p.joint_type for p in model.movable_parts} == {"revolute"}
        for part in model.movable_parts:
            assert abs(part.axis[1]) == pytest.approx(1.0)
            door = np.vstack(meshes[part.link])
            edge = door[:, 2].min() if hinge == "bottom" else door[:, 2].max()
            assert part.origin[2] == pytest.approx(edge, abs=0.03)
            (handle,) = model.handles_of(part.part_id)
            handle_z = np.vstack(meshes[handle.links[0]])[:, 2].mean()
            assert (handle_z - door[:, 2].mean()) * (1 if hinge == "bottom" else -1) > 0
            q = open_amount(part.lower, part.upper)
            T = joint_transform("revolute", np.array(part.axis), np.array(part.origin), q)
            moved = (door @ T[:3, :3].T + T[:3, 3]).mean(axis=0) - door.mean(axis=0)
            assert moved[0] < 0 and moved[2] * (1 if hinge == "top" else -1) > 0
        SapienObject(model.urdf_path)


@pytest.mark.parametrize("inset", [False, True])
def test_varied_drawers_are_thin_and_inset_or_overlay(generator_ranges, tmp_path, inset):
    """assets/storage_furniture=varied_drawers: drawer rows lower than the default's 14 cm, and
    inset fronts flush with the carcass face (overlay fronts stand in front of it); each drawer
    still slides straight out (-x) without touching the body at rest."""
    varied = OmegaConf.to_container(
        compose("assets", ["assets/storage_furniture=varied_drawers"]).assets.generator,
        resolve=True,
    )
    default = generator_ranges["storage_furniture"]
    assert default["inset_drawer_probability"] == 0  # default objects kept
    assert varied["storage_furniture"]["row_min_height"] < default["row_min_height"]
    assert 0 < varied["storage_furniture"]["inset_drawer_probability"] < 1
    ranges = {**varied}
    ranges["storage_furniture"] = {
        **varied["storage_furniture"], "row": {"drawer": 1}, "rows": [5, 5], "height": [0.6, 0.6],
        "inset_drawer_probability": 1.0 if inset else 0.0,
    }
    for index in range(2):
        _, folder = make_object(ranges, "storage_furniture", index, tmp_path / f"d{index}")
        model = load_object(folder)
        urdf = read_urdf(model.urdf_path)
        meshes = link_meshes(folder, urdf)
        face = np.vstack(meshes[urdf.joints[0].child])[:, 0].min()  # the carcass face (-x)
        assert {p.joint_type for p in model.movable_parts} == {"prismatic"}
        for part in model.movable_parts:
            np.testing.assert_allclose(np.abs(part.axis), [1.0, 0.0, 0.0], atol=1e-9)
            drawer = np.vstack(meshes[part.link])
            assert np.ptp(drawer[:, 2]) < default["row_min_height"]
            if inset:
                assert drawer[:, 0].min() == pytest.approx(face, abs=1e-6)
            else:
                assert drawer[:, 0].min() < face - 0.01
            q = open_amount(part.lower, part.upper)
            T = joint_transform("prismatic", np.array(part.axis), np.array(part.origin), q)
            assert T[0, 3] < 0
        assert not clashing_boxes(folder, model)
        SapienObject(model.urdf_path)
