"""The direction benchmark's protocol: which table each (view, part) sample goes into."""

import numpy as np
import pytest

from vitacman.direction import NormalOnlyEstimator, OracleEstimator
from vitacman.eval import direction as ev
from vitacman.eval.methods import Method, ground_truth_flow, no_flow
from vitacman.eval.protocol import MAIN, REASONS, Protocol, paired_handle_pixels, view_angle_deg

H, W, N_PART = 40, 80, 120


def part_rows(rng, x0, n=N_PART, z=2.0):
    """n points of a 0.3 x 0.4 m patch at depth z, left edge at x0 (camera frame)."""
    return np.c_[rng.uniform(x0, x0 + 0.3, n), rng.uniform(-0.2, 0.2, n), np.full(n, z)]


def hand_built_view(rng):
    """Eight parts in front of the camera, each built to fall into one set:

    1 a door opening towards the camera, its handle visible      -> main
    2 a dishwasher rack with a grip                              -> rack_or_tray
    3 a door seen edge-on (it opens sideways, across the view)   -> grazing_or_back_view
    4 a door seen from behind (it opens away from the camera)    -> grazing_or_back_view
    5 a door lever                                               -> lever
    6 a door whose handle is out of view                         -> no_visible_handle
    7 a drawer with 10 points                                    -> too_few_points
    8 a sliding door                                             -> other_part
    """
    semantic = [b"hinge_door", b"rack", b"hinge_door", b"hinge_door", b"hinge_handle",
                b"hinge_door", b"slider_drawer", b"sliding_door"]
    K = len(semantic)
    x0 = -0.15 + 0.5 * np.arange(K)  # part 1 straight ahead, the others to its right
    points = np.concatenate([part_rows(rng, x0[k], 10 if k == 6 else N_PART) for k in range(K)])
    movable = np.repeat(np.arange(1, K + 1, dtype=np.int16), [10 if k == 6 else N_PART
                                                              for k in range(K)])
    axis = np.zeros((K, 3), np.float32)
    origin = np.zeros((K, 3), np.float32)
    joint_type = np.zeros(K, np.int8)
    sign = np.ones(K, np.int8)
    for k in range(K):
        origin[k] = (x0[k], 0.0, 2.0)  # hinges on the left edge
        axis[k] = (0.0, 1.0, 0.0)  # y (down): the patch swings towards -z, the camera
    sign[3] = -1  # part 4 opens away from the camera
    axis[2] = (0.0, 0.0, 1.0)  # part 3 turns about the optical axis: it moves across the view
    for k in (1, 6, 7):  # the rack, the drawer and the sliding door slide
        joint_type[k] = 1
        axis[k] = (0.0, 0.0, -1.0) if k != 7 else (1.0, 0.0, 0.0)
    movable_image = np.zeros((H, W), np.int16)
    holdable_image = np.zeros((H, W), np.int16)
    for k in range(K):
        movable_image[5:35, 10 * k:10 * k + 10] = k + 1
        if k != 5:  # part 6 shows no handle
            holdable_image[15:20, 10 * k + 3:10 * k + 8] = k + 1
    normals = np.tile(np.array([0.0, 0.0, -1.0]), (len(points), 1))
    flows = np.zeros((K, len(points), 3), np.float32)
    for k in range(K):
        on = movable == k + 1
        if joint_type[k]:
            flows[k, on] = 0.02 * sign[k] * axis[k]
        else:
            flows[k, on] = 0.02 * sign[k] * np.cross(axis[k], points[on] - origin[k])
    return {"sample_id": "hand/v000", "category": "door", "points": points.astype(np.float32),
            "normals": normals.astype(np.float32), "movable": movable,
            "holdable": np.zeros(len(points), np.int16), "flows": flows,
            "movable_image": movable_image, "holdable_image": holdable_image,
            "joint_type": joint_type, "joint_axis": axis, "joint_origin": origin,
            "open_sign": sign, "part_semantic": np.array(semantic, "S32")}


METHODS = [Method("normal_only", NormalOnlyEstimator(), no_flow),
           Method("oracle", OracleEstimator(), ground_truth_flow)]


def test_each_hand_built_sample_goes_into_its_table(rng, tmp_path):
    view = hand_built_view(rng)
    records, _ = ev.run_methods([view], METHODS, Protocol(), progress=False)
    sets = [r["set"] for r in records]
    assert sets == [MAIN, "rack_or_tray", "grazing_or_back_view", "grazing_or_back_view",
                    "lever", "no_visible_handle", "too_few_points", "other_part"]
    angles = [r["view_angle_deg"] for r in records]
    assert angles[0] < 5 and 85 < angles[2] < 95 and angles[3] > 120
    assert records[0]["handle_pixels"] == 25 and records[5]["handle_pixels"] == 0
    # the main-table door faces the camera: Normal-only and the oracle are near exact on it
    assert records[0]["errors"][("centroid", "normal_only")] < 1.0
    assert records[0]["errors"][("centroid", "oracle")] < 0.6

    results = ev.analyse(records, ["normal_only", "oracle"], "oracle")
    assert results["samples"] == {MAIN: 1, "rack_or_tray": 1, "lever": 1, "other_part": 1,
                                  "too_few_points": 1, "no_visible_handle": 1,
                                  "grazing_or_back_view": 2, "total": 8}
    assert results["grasps"]["centroid"]["methods"]["oracle"]["n"] == 1
    assert {name: s["n"] for name, s in results["stress_sets"].items()} == {
        "rack_or_tray": 1, "lever": 1, "other_part": 1, "too_few_points": 1,
        "no_visible_handle": 1, "grazing_or_back_view": 2, "all_samples": 8}
    seen_from_behind = results["stress_sets"]["grazing_or_back_view"]["grasps"]["centroid"]
    assert seen_from_behind["methods"]["normal_only"]["n"] == 2  # scored, not dropped

    paths = ev.write_outputs(tmp_path, records, results, ["normal_only", "oracle"], {})
    rows = paths["per_sample"].read_text().splitlines()
    assert rows[0].startswith(",".join(ev.SAMPLE_COLUMNS)) and len(rows) == 9
    second = dict(zip(rows[0].split(","), rows[2].split(","), strict=True))
    assert (second["semantic"], second["set"]) == ("rack", "rack_or_tray")
    assert len(second["points_crc"]) == 8
    table = paths["table"].read_text()
    assert "Main table (the paper's protocol): 1 of 8" in table and "racks and trays | 1" in table
    assert paths["view_angle"].stat().st_size > 5000


def test_criteria_come_from_the_config(rng):
    """Loosening a criterion moves the samples it excluded into the main table."""
    view = hand_built_view(rng)
    loose = Protocol(fronts=("hinge_door", "slider_drawer", "hinge_lid", "slider_lid", "rack"),
                     min_points=5, max_view_angle_deg=180.0)
    records, _ = ev.run_methods([view], METHODS[:1], loose, progress=False)
    assert [r["set"] for r in records] == [MAIN, MAIN, MAIN, MAIN, "lever", "no_visible_handle",
                                           MAIN, "other_part"]
    with pytest.raises(ValueError, match="pairing_min_ratio"):
        Protocol(pairing_min_ratio=0.0)


def test_reason_order_and_view_angle():
    p = Protocol()
    assert p.reason("tray", 3, False, 120.0) == "rack_or_tray"  # what it is comes first
    assert p.reason("translation_tray", 500, True, 10.0) == "rack_or_tray"
    assert p.reason("hinge_lid", 3, False, 120.0) == "too_few_points"
    assert p.reason("hinge_lid", 300, False, 120.0) == "no_visible_handle"
    assert p.reason("hinge_lid", 300, True, 75.0) == "grazing_or_back_view"
    assert p.reason("hinge_lid", 300, True, 74.9) == ""
    assert set(REASONS) >= {p.reason(s, 300, True, 10.0) for s in ("rack", "hinge_handle", "")}
    g = np.array([0.0, 0.0, 2.0])
    assert view_angle_deg(np.array([0.0, 0.0, -1.0]), g) == pytest.approx(0.0)
    assert view_angle_deg(np.array([1.0, 0.0, -1.0]), g) == pytest.approx(45.0)
    assert view_angle_deg(np.array([0.0, 0.0, 1.0]), g) == pytest.approx(180.0)


def test_pairing_rule_on_part_images():
    movable = np.zeros((20, 20), np.int16)
    holdable = np.zeros((20, 20), np.int16)
    movable[:, :10], movable[:, 10:] = 1, 2
    holdable[2:7, 2:7] = 1            # 25 pixels on part 1
    holdable[2:4, 12:14] = 2          # 4 pixels: under min_pixels
    assert paired_handle_pixels(movable, holdable, 20, 0.8) == {1: 25}
    assert paired_handle_pixels(movable, holdable, 4, 0.8) == {1: 25, 2: 4}
    # a lever: its own movable part, holdable of the door it sits on -> paired with the door
    movable[2:7, 2:7] = 3
    assert paired_handle_pixels(movable, holdable, 20, 0.8) == {1: 25}


@pytest.fixture(scope="module")
def door_front_view(tmp_path_factory, renderer):
    """A procedural door, opened a quarter of its range, seen from in front of its leaf at the
    dataset's resolution (640x480: its handle is 20 pixels or more)."""
    from vitacman import sim
    from vitacman.assets.catalog import procedural_catalog
    from vitacman.assets.index import read_index

    result = procedural_catalog(tmp_path_factory.mktemp("door"), ["door"])
    model = read_index(result.index_json)[0].model
    settings = sim.RenderSettings(width=640, height=480)
    sim.configure_renderer(settings)
    scene = sim.ArticulatedScene(model, settings)
    qpos = np.array([p.lower + 0.25 * (p.upper - p.lower) if p.lower == 0.0
                     else p.upper - 0.25 * (p.upper - p.lower) for p in model.movable_parts])
    for i, p in enumerate(model.movable_parts):
        if p.semantic == "hinge_handle":
            qpos[i] = 0.0
    centre = scene.bounds().mean(0)
    T = sim.look_at(centre + np.array([-2.2, 0.0, 0.1]), centre)
    sample, reason = sim.render_view(scene, qpos, T, np.random.default_rng(0),
                                     sim.ViewSettings(max_points=20000, min_visible_points=50))
    assert sample is not None, reason
    return {**sample, "sample_id": f"{model.object_id}/v000", "category": model.category}


def test_rendered_door_front_normal_only_and_oracle(door_front_view):
    """On a rendered door leaf seen at under 45 deg, Normal-only is under 5 deg and the oracle
    under 0.6 deg (the chord of a 0.02 rad opening is 0.57 deg off its tangent)."""
    records, _ = ev.run_methods([door_front_view], METHODS, Protocol(), progress=False)
    fronts = [r for r in records if r["semantic"] == "hinge_door"]
    assert fronts and all(r["set"] == MAIN for r in fronts)
    for r in fronts:
        assert r["view_angle_deg"] < 45.0
        assert r["errors"][("centroid", "normal_only")] < 5.0
        assert r["errors"][("centroid", "oracle")] < 0.6
