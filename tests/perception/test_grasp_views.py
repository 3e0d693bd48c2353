"""Grasp selection on rendered views of generated objects: for every visible handle the grasp
is valid, collision-free against the whole cloud, and its grasp point lies on the handle; a
re-render of the same view at 4x the pixels checks it against the surface between samples."""

import numpy as np
import pytest
from grasp_scenes import points_in_boxes

from vitacman.perception import GraspSettings, GripperModel, grasp_for_part

sim = pytest.importorskip("vitacman.sim")

CATEGORIES = ["storage_furniture", "microwave", "refrigerator", "door", "table", "trash_can"]
VIEWS_PER_OBJECT = 4
MIN_HANDLE_POINTS = 30  # a handle this well seen ...
MIN_SURFACE_POINTS = 30  # ... on a part whose surface around it is seen too


@pytest.fixture(scope="module")
def rendered_views(tmp_path_factory):
    """(category, part id, sample, dense points, dense holdable) for every visible handle in a
    few views per object; the dense cloud is the same view rendered at twice the resolution."""
    from omegaconf import OmegaConf

    from vitacman.assets.catalog import build_catalog
    from vitacman.assets.index import read_index
    from vitacman.config import compose

    try:
        sim.check_rendering()
    except sim.RenderingUnavailable as err:
        pytest.skip(str(err))
    settings = sim.RenderSettings(width=400, height=300)
    dense_settings = sim.RenderSettings(width=800, height=600)
    sim.configure_renderer(settings)
    out = tmp_path_factory.mktemp("grasp_assets")
    cfg = compose("assets", [f"assets.output_dir={out}", "assets.per_category=1",
                             f"assets.categories=[{','.join(CATEGORIES)}]",
                             "assets.progress=false"])
    result = build_catalog(OmegaConf.to_container(cfg.assets, resolve=True),
                           OmegaConf.to_container(cfg.split, resolve=True), 0)
    rng = np.random.default_rng(0)
    cases = []
    for entry in read_index(result.index_json):
        model = entry.model
        scene = sim.ArticulatedScene(model, settings)
        dense_scene = sim.ArticulatedScene(model, dense_settings)
        cams = sim.sample_cameras(scene.bounds(), VIEWS_PER_OBJECT, rng, sim.CameraSampling())
        for T in cams:
            qpos = sim.sample_joint_state(model, rng, sim.JointSampling("partial"))
            sample, _ = sim.render_view(scene, qpos, T, rng,
                                        sim.ViewSettings(max_points=30000, min_visible_points=50))
            if sample is None:
                continue
            dense = None
            for k in range(1, len(model.movable_parts) + 1):
                hold = sample["holdable"] == k
                if hold.sum() < MIN_HANDLE_POINTS:
                    continue
                g0 = sample["points"][hold].mean(0)
                surface = (sample["movable"] == k) & ~hold
                near = np.linalg.norm(sample["points"][surface] - g0, axis=1) < 0.06
                if near.sum() >= MIN_SURFACE_POINTS:
                    if dense is None:
                        dense, _ = sim.render_view(dense_scene, qpos, T, rng, sim.ViewSettings(
                            max_points=10 ** 7, min_visible_points=50))
                    cases.append((model.category, k, sample, dense["points"].astype(np.float64),
                                  dense["holdable"]))
    assert len(cases) >= 10, "too few visible handles rendered"
    return cases


def test_every_visible_handle_gets_a_collision_free_grasp_on_the_handle(rendered_views):
    gripper, settings = GripperModel(), GraspSettings()
    failures, dense_hits = [], []
    for category, k, s, dense_points, dense_holdable in rendered_views:
        r = grasp_for_part(s, k, gripper, np.eye(3), settings)
        if not r.valid:
            failures.append(f"{category} part {k}: {r.reason}")
            continue
        points = s["points"].astype(np.float64)
        # no point of the whole cloud inside the fingers or the palm (with the margin)
        inside = points_in_boxes(points, r.T_cam_gripper, gripper.boxes(r.width),
                                 r.margin - 1e-9)
        assert not inside.any(), f"{category} part {k}: {inside.sum()} points in the gripper"
        # the grasp point is on the handle: within the cloud's spacing of a handle point
        hold = points[s["holdable"] == k]
        spacing = np.median(np.sort(np.linalg.norm(hold[:, None] - hold[None], axis=-1),
                                    axis=1)[:, 1])
        d = np.linalg.norm(hold - r.grasp_point, axis=1).min()
        assert d <= max(0.005, 1.5 * spacing), f"{category} part {k}: g {d * 1000:.1f} mm off"
        # handle points lie between the fingers, the width below the maximum opening
        assert 0 < r.width < gripper.max_opening
        T_inv = np.linalg.inv(r.T_cam_gripper)
        q = hold @ T_inv[:3, :3].T + T_inv[:3, 3]
        between = ((np.abs(q[:, 0]) <= gripper.finger_height / 2)
                   & (np.abs(q[:, 1]) < r.width / 2) & (q[:, 2] <= 0)
                   & (q[:, 2] >= -gripper.finger_length))
        assert between.sum() >= settings.min_enclosed_points
        # against the dense re-render (zero margin): nothing but the handle ever intrudes
        inside = points_in_boxes(dense_points, r.T_cam_gripper, gripper.boxes(r.width), 0.0)
        assert not (inside & (dense_holdable != k)).any(), f"{category} part {k}"
        dense_hits.append(int(inside.sum()))
    assert not failures, "\n".join(failures)
    # the margin covers the surface between samples in most views; where a handle is seen by
    # only a few pixels across, the dense view can still find it inside the fingers
    clean = np.mean(np.array(dense_hits) == 0)
    assert clean >= 0.8, f"dense re-render finds the handle inside the fingers: {dense_hits}"
