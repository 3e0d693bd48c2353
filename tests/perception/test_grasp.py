"""Grasp selection on ray-cast synthetic handles: bar, knob, too wide, home symmetry, errors."""

import math

import numpy as np
import pytest
from grasp_scenes import Box, bar_handle, door, knob, points_in_boxes, raycast

from vitacman.geometry import axis_angle_to_matrix, make_transform
from vitacman.perception import (
    GraspSettings,
    GripperModel,
    export_gripper_ply,
    gripper_mesh,
    load_gripper_config,
    rotation_distance,
    select_grasp,
)

GRIPPER = GripperModel()
SETTINGS = GraspSettings()
M = SETTINGS.margin


def grasp(scene, **kw):
    return select_grasp(scene["points"], scene["normals"], scene["movable"], scene["holdable"],
                        kw.pop("gripper", GRIPPER), kw.pop("home", None),
                        kw.pop("settings", SETTINGS))


def Rz(deg):
    return axis_angle_to_matrix(np.array([0.0, 0.0, 1.0]), np.float64(math.radians(deg)))


def tilted_camera(axis, deg, centre=(0.05, 0.0, 0.8)):
    """A camera rotated by `deg` about `axis` around the handle's region (object frame)."""
    R = axis_angle_to_matrix(np.asarray(axis, float), np.float64(math.radians(deg)))
    c = np.asarray(centre)
    return make_transform(R, c - R @ c)


def assert_collision_free(scene, result, gripper=GRIPPER):
    """No point within the result's margin of the finger and palm boxes (brute force)."""
    assert M <= result.margin < M + 0.004  # margin + the handle's point spacing
    inside = points_in_boxes(scene["points"], result.T_cam_gripper, gripper.boxes(result.width),
                             result.margin - 1e-9)
    assert not inside.any(), f"{inside.sum()} points inside the gripper: {scene['labels'][inside]}"


def smallest_free_width(scene, result, gripper=GRIPPER, step=1e-4):
    """Brute force: the smallest width on a grid at which no point is inside the finger boxes
    (grown by the result's margin) at the result's pose."""
    T_inv = np.linalg.inv(result.T_cam_gripper)
    q = scene["points"] @ T_inv[:3, :3].T + T_inv[:3, 3]
    reach = np.array([gripper.finger_height / 2, gripper.max_opening / 2
                      + gripper.finger_thickness, gripper.finger_length]) + 2 * result.margin
    q = q[(np.abs(q[:, 0]) <= reach[0]) & (np.abs(q[:, 1]) <= reach[1])
          & (q[:, 2] >= -reach[2]) & (q[:, 2] <= 2 * result.margin)]  # all fingers can reach
    widths = np.arange(0.0, gripper.max_opening, step)
    boxes = np.stack([gripper.boxes(w)[:2] for w in widths])  # (W, 2 fingers, lo/hi, 3)
    lo, hi = boxes[:, :, None, 0] - result.margin, boxes[:, :, None, 1] + result.margin
    hit = ((q >= lo) & (q <= hi)).all(-1).any((1, 2))  # (W,)
    return widths[np.argmax(~hit)] if (~hit).any() else math.nan


@pytest.fixture(scope="module")
def bar_scene():
    return raycast(door(bar_handle(thickness=0.015, along="y")))


@pytest.mark.parametrize("along, tilt", [("y", None), ("x", None), ("y", ((1, 0, 0), 25.0)),
                                         ("x", ((0, 1, 1), 30.0))])
def test_bar_handle_grasp_straddles_the_bar(along, tilt):
    thickness, standoff = 0.015, 0.035
    T_obj_cam = None if tilt is None else tilted_camera(*tilt)
    scene = raycast(door(bar_handle(thickness=thickness, standoff=standoff, along=along)),
                    T_obj_cam)
    r = grasp(scene, settings=GraspSettings(width_tolerance=0.0))  # the narrowest rotation
    assert r.valid, r.reason
    r_default = grasp(scene)  # widths within 2 mm of it tie; the one nearer home wins
    R_cam_obj = np.eye(3) if T_obj_cam is None else T_obj_cam[:3, :3].T
    bar_axis = R_cam_obj @ np.eye(3)[0 if along == "x" else 1]
    door_normal_in = R_cam_obj @ np.array([0.0, 0.0, 1.0])  # into the door
    R = r.T_cam_gripper[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0)
    assert np.degrees(np.arccos(min(1.0, R[:, 2] @ door_normal_in))) < 0.5  # approach into the door
    # closing across the bar: the narrowest sampled rotation is one of the two beside the
    # exact perpendicular (5 degree steps); with the width tolerance, within two steps
    assert abs(R[:, 1] @ bar_axis) < math.sin(math.radians(5.1))
    assert abs(r_default.T_cam_gripper[:3, 1] @ bar_axis) < math.sin(math.radians(10.1))
    assert r_default.width <= r.width + SETTINGS.width_tolerance + 1e-12
    assert_collision_free(scene, r_default)
    # width just over the thickness: the visible bar plus the margin on both sides
    assert thickness <= r.width <= thickness + 2 * r.margin + 0.003
    assert_collision_free(scene, r)
    # the bisection found the smallest free opening at this pose (brute force on a grid)
    assert r.width == pytest.approx(smallest_free_width(scene, r), abs=2.5e-4)
    # the bar's centre line lies between the fingers, the fingertips past its front face
    bar_centre = R_cam_obj @ (np.array([0.05, 0.0, 0.8 - standoff - thickness / 2])
                              - (np.zeros(3) if T_obj_cam is None else T_obj_cam[:3, 3]))
    q = R.T @ (bar_centre - r.T_cam_gripper[:3, 3])
    assert abs(q[1]) < r.width / 2 - thickness / 2 + 1e-3
    assert -GRIPPER.finger_length < q[2] < 0.0
    assert r.depth == pytest.approx(SETTINGS.approach_depth)  # room behind the bar: no back-off
    # the grasp point is the holdable centroid (facing-weighted): on the bar's front
    assert np.linalg.norm(scene["points"][scene["holdable"]] - r.grasp_point, axis=1).min() < 3e-3
    np.testing.assert_allclose(r.T_cam_gripper[:3, 3], r.grasp_point + r.depth * r.approach)


def test_knob_grasp_width_is_the_diameter_and_depth_backs_off_from_the_door():
    radius, cap, stem = 0.018, 0.02, 0.012
    # finer pixels (1.3 mm at the knob): the visible rim is within a pixel of the true one
    scene = raycast(door(knob(radius=radius, cap=cap, stem=stem)), width=480, height=360, f=600)
    settings = GraspSettings(approach_depth=0.05)  # deeper than the knob: must back off
    r = grasp(scene, settings=settings)
    assert r.valid, r.reason
    assert 2 * (radius + r.margin) - 3e-3 <= r.width <= 2 * (radius + r.margin) + 1e-3
    assert_collision_free(scene, r)
    # fingertips stop short of the door by at least the margin, within one back-off step
    gap = (0.8 - r.T_cam_gripper[2, 3])
    assert r.margin <= gap <= r.margin + settings.depth_step + 1e-9
    assert r.depth < settings.approach_depth
    # all rotations are about equally good on a round knob
    assert np.nanmax(r.widths) - np.nanmin(r.widths) < 3.5e-3
    assert np.isfinite(r.widths).all()


def test_a_handle_too_wide_for_the_gripper_gives_the_reason():
    scene = raycast(door(knob(radius=0.06, centre=(0.0, 0.0))))
    r = grasp(scene)
    assert not r.valid and r.T_cam_gripper is None
    assert "too wide" in r.reason and "85.0 mm" in r.reason
    assert np.isnan(r.widths).all()
    # a gripper that opens wide enough takes it
    wide = GripperModel(max_opening=0.16)
    r_wide = grasp(scene, gripper=wide)
    assert r_wide.valid, r_wide.reason
    assert_collision_free(scene, r_wide, wide)


def test_boxed_in_handle_has_no_grasp_rather_than_a_colliding_one():
    # walls on both sides of the bar, 5 cm apart: the open gripper fits in no rotation
    walls = [Box((0.05 + s * 0.025 - 0.005, -0.2, 0.74), (0.05 + s * 0.025 + 0.005, 0.2, 0.8),
                 "body") for s in (-1, 1)]
    scene = raycast(door([*bar_handle(thickness=0.015, along="y"), *walls]))
    r = grasp(scene)
    assert not r.valid and r.T_cam_gripper is None
    assert "collide" in r.reason
    # without the walls the same bar is graspable
    assert grasp(raycast(door(bar_handle(thickness=0.015, along="y")))).valid


def test_knob_under_an_overhang_is_held_between_the_pads_not_grazed_at_its_front():
    # a knob 2 mm below a fixed overhang whose front is 6 mm behind the knob's front face (a
    # drawer knob under a tabletop): closing across the overhang admits the fingertips only
    # up to the knob's front (the margin, 5.4 mm here, keeps them off the overhang), where the
    # pads would close on air; the grasp must close along the overhang instead, with the knob
    # between the pads (a table_0008 rollout failure)
    radius, cap, stem, centre = 0.018, 0.02, 0.015, (0.05, 0.0)
    front = 0.8 - stem - cap  # the knob's front face (object z; the camera looks along +z)
    overhang = Box((-0.1, -radius - 0.002 - 0.03, front + 0.006),
                   (0.2, -radius - 0.002, 0.8), "body")  # above the knob (image y is down)
    scene = raycast(door([*knob(radius=radius, cap=cap, stem=stem, centre=centre), overhang]))
    r = grasp(scene)
    assert r.valid, r.reason
    assert_collision_free(scene, r)
    assert abs(r.T_cam_gripper[:3, 1] @ [0.0, 1.0, 0.0]) < math.sin(math.radians(10.0))
    # the fingertips are past the knob's front by contact_depth or more, and that many
    # handle points lie inside the finger boxes' extent between the fingers
    assert r.depth >= SETTINGS.contact_depth
    T_inv = np.linalg.inv(r.T_cam_gripper)
    q = scene["points"][scene["holdable"]] @ T_inv[:3, :3].T + T_inv[:3, 3]
    held = ((np.abs(q[:, 0]) <= GRIPPER.finger_height / 2) & (np.abs(q[:, 1]) < r.width / 2)
            & (q[:, 2] >= -GRIPPER.finger_length) & (q[:, 2] <= -SETTINGS.contact_depth))
    assert held.sum() >= SETTINGS.min_enclosed_points
    front_cam = np.array([centre[0], centre[1], front])  # identity camera: object = camera
    assert (T_inv[:3, :3] @ front_cam + T_inv[:3, 3])[2] <= -SETTINGS.contact_depth
    with pytest.raises(ValueError, match="contact_depth"):
        GraspSettings(contact_depth=-0.001)


@pytest.mark.parametrize("gap", [0.003, 0.03])
def test_edge_pull_flush_under_an_overhang_has_no_grasp_and_the_reason_says_where(gap):
    # a 13 mm lip 16 mm off the door, `gap` below a fixed slab whose front is 23 mm in front
    # of the lip's front (a drawer's edge pull under a tabletop, table_0003): 3 mm leaves no
    # room for a finger above it, 3 cm does
    handle = Box((-0.038, -0.2, 0.784), (0.038, -0.187, 0.8), "handle")
    overhang = Box((-0.3, -0.26, 0.761), (0.3, -0.2 - gap, 0.83), "body")
    scene = raycast(door([handle, overhang]), look_at((0.0, -0.19, 0.0), (0.0, -0.19, 0.8)))
    r = grasp(scene)
    if gap > 0.01:
        assert r.valid, r.reason
        assert_collision_free(scene, r)
        return
    assert not r.valid and r.T_cam_gripper is None
    assert "surface lies between the fingertips" in r.reason
    assert "23.0 mm in front of the handle's front (an overhang?)" in r.reason
    assert f"a finger needs {(GRIPPER.finger_thickness + r.margin) * 1000:.1f} mm" in r.reason


@pytest.mark.parametrize("home_deg", [80.0, 100.0])
def test_symmetry_picks_the_pose_nearer_home(bar_scene, home_deg):
    # the feasible minimal-width rotations close along the camera x axis (bar along y); the two
    # homes differ by pi about the approach and must give the two flipped twins of that grasp
    r_a = grasp(bar_scene, home=Rz(home_deg))
    r_b = grasp(bar_scene, home=Rz(home_deg + 180.0))
    assert r_a.valid and r_b.valid
    Ra, Rb = r_a.T_cam_gripper[:3, :3], r_b.T_cam_gripper[:3, :3]
    np.testing.assert_allclose(Ra, Rb @ np.diag([-1.0, -1.0, 1.0]), atol=1e-9)
    np.testing.assert_allclose(r_a.T_cam_gripper[:3, 3], r_b.T_cam_gripper[:3, 3])
    assert r_a.width == r_b.width
    for r, home in ((r_a, Rz(home_deg)), (r_b, Rz(home_deg + 180.0))):
        assert r.home_distance == pytest.approx(math.radians(10.0), abs=1e-6)
        assert float(rotation_distance(r.T_cam_gripper[:3, :3], home)) == pytest.approx(
            r.home_distance)
        assert r.T_cam_gripper[:3, 1] @ home[:, 1] > 0.9  # closing axis on home's side


def test_on_a_round_knob_the_home_orientation_decides():
    scene = raycast(door(knob()), width=480, height=360, f=600)
    settings = GraspSettings(width_tolerance=0.005)  # every rotation ties on width
    for deg in (0.0, 40.0, 135.0, 250.0):
        home = Rz(deg)
        r = grasp(scene, home=home, settings=settings)
        assert r.valid
        # the sampled rotations start at home's closing axis: reachable up to the approach tilt
        assert r.home_distance < math.radians(0.5)
        assert r.T_cam_gripper[:3, 1] @ home[:, 1] > math.cos(math.radians(0.5))
        assert r.angle == pytest.approx(0.0)


def test_bad_input_raises_and_empty_handle_gives_reasons(bar_scene):
    p, n, mov, hold = (bar_scene[k] for k in ("points", "normals", "movable", "holdable"))
    with pytest.raises(ValueError, match="points_cam"):
        select_grasp(p[:, :2], n, mov, hold)
    with pytest.raises(ValueError, match="normals_cam"):
        select_grasp(p, n[:-1], mov, hold)
    with pytest.raises(ValueError, match="normals_cam is required"):
        select_grasp(p, None, mov, hold)
    with pytest.raises(ValueError, match="boolean"):
        select_grasp(p, n, mov.astype(np.int16), hold)
    with pytest.raises(ValueError, match="shape"):
        select_grasp(p, n, mov, hold[:-1])
    with pytest.raises(ValueError, match="rotation"):
        select_grasp(p, n, mov, hold, home_orientation=2 * np.eye(3))
    with pytest.raises(ValueError, match="rotation"):
        select_grasp(p, n, mov, hold, home_orientation=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="positive"):
        GripperModel(max_opening=-0.01)
    with pytest.raises(ValueError, match="min_depth"):
        GraspSettings(min_depth=0.05, approach_depth=0.01)

    r = select_grasp(p, n, mov, np.zeros_like(hold))
    assert not r.valid and "empty holdable" in r.reason
    r = select_grasp(p, n, hold, hold)  # the part is only its handle: no surface normals
    assert not r.valid and "normals" in r.reason
    bad_n = n.copy()
    bad_n[mov & ~hold] = np.nan
    r = select_grasp(p, bad_n, mov, hold)
    assert not r.valid and "normals" in r.reason
    # non-finite points are ignored, not an error
    p_nan = p.copy()
    p_nan[::50] = np.nan
    r = select_grasp(p_nan, n, mov, hold)
    assert r.valid and np.isfinite(r.T_cam_gripper).all()


def test_grasp_is_equivariant_under_a_rigid_motion_of_the_cloud(bar_scene):
    R = axis_angle_to_matrix(np.array([0.3, -0.5, 0.8]), np.float64(0.7))
    t = np.array([0.1, -0.05, 0.2])
    T = make_transform(R, t)
    moved = dict(bar_scene, points=bar_scene["points"] @ R.T + t,
                 normals=bar_scene["normals"] @ R.T)
    home = np.eye(3)
    r0 = grasp(bar_scene, home=home)
    r1 = grasp(moved, home=R @ home)  # the home moves with the scene
    assert r0.valid and r1.valid
    np.testing.assert_allclose(r1.T_cam_gripper, T @ r0.T_cam_gripper, atol=1e-6)
    assert r1.width == pytest.approx(r0.width, abs=2e-4)


def test_gripper_ply_export_matches_the_boxes(tmp_path, bar_scene):
    r = grasp(bar_scene)
    path = export_gripper_ply(tmp_path / "sub" / "grasp.ply", GRIPPER, r.width, r.T_cam_gripper)
    assert [p.name for p in path.parent.iterdir()] == ["grasp.ply"]  # no temporary left over
    lines = path.read_text().splitlines()
    end = lines.index("end_header")
    assert "element vertex 24" in lines and "element face 36" in lines
    verts = np.array([[float(x) for x in row.split()[:3]] for row in lines[end + 1:end + 25]])
    faces = np.array([[int(x) for x in row.split()[1:]] for row in lines[end + 25:]])
    assert len(faces) == 36
    v_ref, f_ref, _ = gripper_mesh(GRIPPER, r.width, r.T_cam_gripper)
    np.testing.assert_allclose(verts, v_ref, atol=1e-6)
    np.testing.assert_array_equal(faces, f_ref)
    # corners = the boxes moved by the pose; every triangle faces out of its box
    boxes = GRIPPER.boxes(r.width)
    T_inv = np.linalg.inv(r.T_cam_gripper)
    local = verts @ T_inv[:3, :3].T + T_inv[:3, 3]
    for k, (lo, hi) in enumerate(boxes):
        box_v = local[8 * k:8 * k + 8]
        np.testing.assert_allclose(box_v.min(0), lo, atol=1e-6)
        np.testing.assert_allclose(box_v.max(0), hi, atol=1e-6)
    tri = local[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    centre = np.repeat([(lo + hi) / 2 for lo, hi in boxes], 12, axis=0)
    assert ((normal * (tri.mean(1) - centre)).sum(1) > 0).all()
    # the export's finger boxes are where the collision test put them: none holds a point
    assert not points_in_boxes(bar_scene["points"], r.T_cam_gripper, boxes, 0.0).any()


def test_config_group_composes_into_the_models():
    from vitacman.config import compose

    cfg = compose("infer", ["+gripper=default", "gripper.max_opening=0.1"])
    gripper, settings, home = load_gripper_config(cfg.gripper)
    assert gripper.max_opening == 0.1
    assert gripper.palm_width == pytest.approx(0.1 + 2 * gripper.finger_thickness)
    assert settings.rotation_step_deg == 5.0 and settings == GraspSettings()
    np.testing.assert_array_equal(home, np.eye(3))
    with pytest.raises(ValueError, match="unknown"):
        load_gripper_config({"finger_lenght": 0.05})


def look_at(eye, target):
    """Object <- camera pose of an OpenCV camera at `eye` looking at `target` (object y down)."""
    z = np.subtract(target, eye) / np.linalg.norm(np.subtract(target, eye))
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = np.c_[x, np.cross(z, x), z], eye
    return T


def test_edge_pull_flush_with_the_door_edge_is_approached_from_the_front():
    from vitacman.perception.grasp import normal_modes

    # a 4 cm thick door; a 12 mm lip standing 2 cm off its front, flush with its top face;
    # seen from above, the top face dominates the normals around the handle
    shapes = [Box((-0.2, -0.3, 0.8), (0.2, 0.3, 0.84), "door"),
              Box((-0.08, -0.3, 0.78), (0.08, -0.288, 0.8), "handle"),
              Box((-0.3, -0.25, 0.845), (0.3, 0.4, 1.1), "body")]
    T_obj_cam = look_at((0.0, -0.7, 0.5), (0.0, -0.3, 0.8))
    scene = raycast(shapes, T_obj_cam, width=400, height=300, f=400)
    R = T_obj_cam[:3, :3]  # object <- camera
    hold, mov = scene["holdable"], scene["movable"]
    g0 = scene["points"][hold].mean(0)
    near = mov & ~hold & (np.linalg.norm(scene["points"] - g0, axis=1) < SETTINGS.normal_radius)
    modes = normal_modes(scene["normals"][near], SETTINGS.mode_window_deg,
                         SETTINGS.max_approaches, SETTINGS.min_mode_fraction,
                         SETTINGS.min_mode_normals)
    assert len(modes) == 2
    np.testing.assert_allclose(R @ modes[0], [0, -1, 0], atol=1e-6)  # the top face first
    np.testing.assert_allclose(R @ modes[1], [0, 0, -1], atol=1e-6)  # then the front
    r = grasp(scene)
    assert r.valid, r.reason
    np.testing.assert_allclose(R @ r.approach, [0, 0, 1], atol=1e-6)  # into the front face
    assert 0.012 <= r.width <= 0.012 + 2 * r.margin + 0.003  # across the lip's thickness
    tip_obj = R @ r.T_cam_gripper[:3, 3] + T_obj_cam[:3, 3]
    assert 0.8 - r.margin - SETTINGS.depth_step - 2e-3 <= tip_obj[2] <= 0.8 - r.margin
    # (fingertips stop a margin before the front face, backed off by whole depth steps)
    assert_collision_free(scene, r)
    # with the top face as the only approach there is no grasp, and the reason says why
    r_top = grasp(scene, settings=GraspSettings(max_approaches=1))
    assert not r_top.valid and "no room for the fingertips" in r_top.reason  # lip flush with it


def test_result_as_dict_is_json_and_part_helper_checks_the_id(bar_scene):
    import json

    from vitacman.perception import grasp_for_part

    r = grasp(bar_scene)
    d = json.loads(json.dumps(r.as_dict(), allow_nan=False))
    np.testing.assert_allclose(d["T_cam_gripper"], r.T_cam_gripper)
    assert d["valid"] is True and d["width"] == r.width
    assert d["widths"].count(None) == int(np.isnan(r.widths).sum())
    sample = {"points": bar_scene["points"], "normals": bar_scene["normals"],
              "movable": bar_scene["movable"].astype(np.int16),
              "holdable": bar_scene["holdable"].astype(np.int16)}
    r_part = grasp_for_part(sample, 1, GRIPPER, None, SETTINGS)
    np.testing.assert_allclose(r_part.T_cam_gripper, r.T_cam_gripper)
    with pytest.raises(ValueError, match="part_id"):
        grasp_for_part(sample, 0)
    assert not grasp_for_part(sample, 2).valid  # no such part: empty holdable mask


def test_home_closing_axis_along_the_approach_still_gives_a_frame():
    from vitacman.perception import approach_frames

    home = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # home's y = camera z = approach
    R = approach_frames(np.array([0.0, 0.0, 1.0]), home, np.array([0.0, 0.5]))
    for Rk in R:
        np.testing.assert_allclose(Rk.T @ Rk, np.eye(3), atol=1e-12)
        assert np.linalg.det(Rk) == pytest.approx(1.0)
        np.testing.assert_allclose(Rk[:, 2], [0, 0, 1])
    np.testing.assert_allclose(R[0][:, 1], home[:, 0])  # falls back to home's x axis


def test_write_ply_points_only_and_replaces_atomically(tmp_path):
    from vitacman.perception import write_ply

    pts = np.array([[0.0, 0.1, 0.2], [1.0, -1.0, 0.5]])
    path = write_ply(tmp_path / "cloud.ply", pts, colors=np.array([[255, 0, 0], [0, 255, 0]]))
    text = path.read_text().splitlines()
    assert "element vertex 2" in text and "element face 0" in text
    assert text[text.index("end_header") + 1:] == ["0.000000 0.100000 0.200000 255 0 0",
                                                  "1.000000 -1.000000 0.500000 0 255 0"]
    write_ply(path, pts[:1])  # overwrite in place, nothing else left in the folder
    assert "element vertex 1" in path.read_text()
    assert [p.name for p in tmp_path.iterdir()] == ["cloud.ply"]
