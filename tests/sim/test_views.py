"""Rendered views: ground-truth flow, normals and labels checked against independent renders."""

import numpy as np
import pytest

from vitacman.geometry import apply_transform, joint_direction, joint_transform, project_points

sim = pytest.importorskip("vitacman.sim")


@pytest.fixture(scope="module")
def settings(renderer):
    """320x240 rasterisation, once a rendering device is known to exist."""
    settings = sim.RenderSettings(width=320, height=240)
    sim.configure_renderer(settings)
    return settings


@pytest.fixture(scope="module")
def fixture_scene(partnet_dir, settings):
    from vitacman.assets import load_object

    return sim.ArticulatedScene(load_object(partnet_dir), settings)


@pytest.fixture(scope="module")
def fixture_view(fixture_scene):
    rng = np.random.default_rng(3)
    qpos = np.array([0.6, 0.35])
    T = sim.look_at(np.array([-2.4, 0.5, 0.9]), np.array([0.0, 0.0, 0.0]))
    sample, reason = sim.render_view(fixture_scene, qpos, T, rng, sim.ViewSettings())
    assert sample is not None, reason
    return qpos, T, sample


@pytest.fixture(scope="module")
def drawer_scene_view(tmp_path_factory, settings):
    """A procedural storage furniture with two drawers (prismatic joints), half open."""
    from vitacman.assets.catalog import procedural_catalog
    from vitacman.assets.index import read_index

    result = procedural_catalog(tmp_path_factory.mktemp("drawers"), ["storage_furniture"])

    model = read_index(result.index_json)[0].model
    assert set(model.joint_types) == {"prismatic"}  # seed 0 draws a chest of drawers
    scene = sim.ArticulatedScene(model, settings)
    qpos = np.array([0.5 * (p.lower + p.upper) for p in model.movable_parts])
    centre = scene.bounds().mean(0)
    T = sim.look_at(centre + np.array([-2.0, -0.6, 0.8]), centre)
    sample, reason = sim.render_view(scene, qpos, T, np.random.default_rng(0), sim.ViewSettings())
    assert sample is not None, reason
    return scene, qpos, T, sample


@pytest.fixture(params=["partnet_fixture", "procedural_drawers"])
def scene_view(request):
    if request.param == "partnet_fixture":
        scene = request.getfixturevalue("fixture_scene")
        return (scene, *request.getfixturevalue("fixture_view"))
    return request.getfixturevalue("drawer_scene_view")


def test_fixture_renders_with_doors_and_handles_labelled(fixture_scene, fixture_view):
    _, _, s = fixture_view
    assert set(np.unique(s["movable_image"])) == {0, 1, 2}
    assert set(np.unique(s["holdable_image"])) == {0, 1, 2}
    assert (s["depth"][s["holdable_image"] > 0] > 0).all()
    assert s["visible_points"].min() > 100
    assert s["rgb"].std() > 5  # not a blank image


def test_masks_equal_the_segmentation_of_each_parts_links(scene_view):
    scene, qpos, T, s = scene_view
    frame = scene.render(T)
    model = scene.model
    for part in model.movable_parts:
        ids = [scene.links[name].entity.per_scene_id for name in part.links]
        np.testing.assert_array_equal(s["movable_image"] == part.part_id,
                                      np.isin(frame["entity"], ids))
    for handle in model.holdable_parts:
        ids = [scene.links[name].entity.per_scene_id for name in handle.links]
        assert (s["holdable_image"][np.isin(frame["entity"], ids)] == handle.part_id).all()


def test_points_normals_and_pixels_agree(scene_view):
    _, _, _, s = scene_view
    v, u = s["pixels"].T
    np.testing.assert_allclose(project_points(s["points"].astype(np.float64), s["intrinsics"]),
                               np.c_[u, v], atol=2e-3)
    np.testing.assert_allclose(s["points"][:, 2], s["depth"][v, u])
    np.testing.assert_allclose(np.linalg.norm(s["normals"], axis=1), 1.0, atol=1e-5)
    assert ((s["normals"] * s["points"]).sum(1) < 0).all()  # towards the camera
    np.testing.assert_array_equal(s["movable"], s["movable_image"][v, u])
    np.testing.assert_array_equal(s["colors"], s["rgb"][v, u])


def test_flow_moves_points_onto_the_part_in_a_render_of_the_opened_state(scene_view):
    scene, qpos, T, s = scene_view
    K = s["intrinsics"].astype(np.float64)
    for i, part in enumerate(scene.model.movable_parts):
        if s["visible_points"][i] < 50:
            continue
        opened = qpos.copy()
        opened[i] += s["open_sign"][i] * s["flow_delta"][i]
        scene.set_qpos(opened)
        frame = scene.render(T)
        scene.set_qpos(qpos)
        movable_after, _ = scene.part_images(frame["entity"])
        on_part = s["movable"] == part.part_id
        moved = s["points"][on_part] + s["flows"][i][on_part]
        uv = np.rint(project_points(moved.astype(np.float64), K)).astype(int)
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < 320) & (uv[:, 1] >= 0) & (uv[:, 1] < 240)
        uv, moved = uv[inside], moved[inside]
        rendered = frame["depth"][uv[:, 1], uv[:, 0]]
        seen = ~((rendered > 0) & (rendered < moved[:, 2] - 0.01))  # not hidden by another part
        hit = movable_after[uv[:, 1], uv[:, 0]] == part.part_id
        assert seen.mean() > 0.8
        assert hit[seen].mean() > 0.97, (part.joint_name, hit[seen].mean())
        hit &= seen
        depth_err = np.abs(frame["depth"][uv[:, 1], uv[:, 0]] - moved[:, 2])[hit]
        assert np.median(depth_err) < 3e-3  # a few mm at ~2.5 m: pixel-scale
        # zero flow on every point that is not on the moving links
        assert np.abs(s["flows"][i][s["movable"] != part.part_id]).max() == 0.0
        # the recorded joint (axis, origin, sign, delta in camera frame) reproduces the flow
        T_joint = joint_transform(part.joint_type, s["joint_axis"][i].astype(np.float64),
                                  s["joint_origin"][i].astype(np.float64),
                                  float(s["open_sign"][i]) * float(s["flow_delta"][i]))
        p = s["points"][on_part].astype(np.float64)
        np.testing.assert_allclose(s["flows"][i][on_part], apply_transform(T_joint, p) - p,
                                   atol=2e-6)
        # and its instantaneous direction agrees with the flow to half the perturbation
        d = joint_direction(part.joint_type, s["joint_axis"][i], s["joint_origin"][i], p,
                            float(s["open_sign"][i]))
        f = s["flows"][i][on_part]
        cos = (d * f).sum(1) / np.linalg.norm(f, axis=1)
        half_delta = np.degrees(s["flow_delta"][i]) / 2
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < half_delta + 0.2


def test_look_at_keeps_the_world_up_at_the_top_of_the_image():
    """OpenCV axes (x right, y down): from the front (-x, z up) a point above the target is
    above the image centre, one to the viewer's right (-y) is right of it."""
    T = sim.look_at(np.array([-2.0, 0.0, 0.0]), np.zeros(3))
    T_cam_world = np.linalg.inv(T)

    def cam(p):
        return T_cam_world[:3, :3] @ np.asarray(p, float) + T_cam_world[:3, 3]

    assert cam([0.0, 0.0, 0.5])[1] < 0 and cam([0.0, -0.5, 0.0])[0] > 0
    assert cam([0.0, 0.0, 0.0])[2] == pytest.approx(2.0)
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)
