"""The flow diagnosis on flows whose errors are known by construction."""

import numpy as np
import pytest

from vitacman.eval.flow_diagnosis import STATS, diagnosis_markdown, flow_stats, group_table
from vitacman.geometry import axis_angle_to_matrix


def door(n=400, seed=0):
    """Points of a 0.6 x 0.8 m door in z=0 hinged on the y axis; its true flow for 0.01 rad."""
    gen = np.random.default_rng(seed)
    points = np.c_[gen.uniform(0.02, 0.6, n), gen.uniform(0, 0.8, n), np.zeros(n)]
    flow = np.cross([0.0, 0.01, 0.0], points)  # omega x r: along -z, growing with x
    return points, flow


def test_a_half_size_rigid_prediction_is_right_but_short():
    points, truth = door()
    s = flow_stats(points, 0.5 * truth, truth, points.mean(0))
    assert s["angle_deg"] == pytest.approx(0.0, abs=1e-6)
    assert s["mean_angle_deg"] == pytest.approx(0.0, abs=1e-6)
    assert s["magnitude_ratio"] == pytest.approx(0.5)
    assert s["profile_corr"] == pytest.approx(1.0)
    assert s["nonrigid"] < 1e-2  # a scaled small rotation is still (to first order) rigid
    r = np.sqrt(((points - points.mean(0)) ** 2).sum(1).mean())
    assert s["lever_m"] == pytest.approx(r)


def test_a_turned_flow_and_a_noisy_flow():
    points, truth = door()
    turn = axis_angle_to_matrix(np.array([1.0, 0.0, 0.0]), np.radians(30.0))
    s = flow_stats(points, truth @ turn.T, truth, points.mean(0))
    assert s["angle_deg"] == pytest.approx(30.0, abs=1e-6)
    noise = np.random.default_rng(1).normal(0.0, 0.003, truth.shape)
    noisy = flow_stats(points, truth + noise, truth, points.mean(0))
    assert noisy["nonrigid"] > 0.3 and noisy["angle_deg"] > 10.0
    flat = flow_stats(points, np.tile([0.0, 0.0, -0.003], (len(points), 1)), truth,
                      points.mean(0))
    assert np.isnan(flat["profile_corr"]) and flat["angle_deg"] == pytest.approx(0.0, abs=1e-6)


def test_the_camera_tilt_is_signed_towards_the_camera():
    """A door 1 m in front of the camera (camera frame, camera at the origin) opening along -z
    (towards the camera): a prediction turned towards the camera's side reads positive, the
    same turn the other way negative, a turn about the line to the camera zero."""
    points, truth = door()
    points = points + [0.0, 0.0, 1.0]
    g = points.mean(0)
    t = truth.mean(0) / np.linalg.norm(truth.mean(0))
    side = -g - (-g @ t) * t
    side /= np.linalg.norm(side)
    axis = np.cross(t, side)  # turns t within the plane of t and the line to the camera
    for deg in (10.0, -10.0):
        turned = truth @ axis_angle_to_matrix(axis, np.radians(deg)).T
        assert flow_stats(points, turned, truth, g)["camera_tilt_deg"] == pytest.approx(deg)
    about = truth @ axis_angle_to_matrix(side, np.radians(20.0)).T  # out of that plane
    assert flow_stats(points, about, truth, g)["camera_tilt_deg"] == pytest.approx(0.0, abs=1e-6)
    head_on = np.tile(-g / np.linalg.norm(g), (len(points), 1))  # the camera along the flow
    assert np.isnan(flow_stats(points, head_on, head_on, g)["camera_tilt_deg"])


def test_no_moving_point_gives_nan_and_tables_group_samples():
    points, truth = door(50)
    assert all(np.isnan(v) for v in flow_stats(points, truth, 0 * truth, points[0]).values())
    good = flow_stats(points, truth, truth, points.mean(0))
    records = [{"category": c, "joint_type": "revolute", "flow": {"vitacman": good},
                "errors": {("centroid", "vitacman"): e}} for c, e in
               (("door", 2.0), ("door", 4.0), ("oven", 8.0))]
    rows = group_table(records, ["vitacman"], "category")
    assert [(r["category"], r["n"], r["error_deg"]) for r in rows] == [("door", 2, 3.0),
                                                                       ("oven", 1, 8.0)]
    assert set(STATS) <= set(rows[0])
    table = diagnosis_markdown(records, ["vitacman"])
    assert "| door | vitacman | 2 | 3.00 |" in table and "| revolute | vitacman | 3 |" in table


def test_per_sample_rows_and_large_errors_say_whether_the_flow_was_wrong(tmp_path):
    """Two large errors: one whose mean flow is turned 90 deg (the net's), one whose flow is
    right (the estimator's); the per-sample CSV, the summary line and the scatter plot."""
    import matplotlib.image as mpimg

    from vitacman.eval.direction import write_flow_diagnosis
    from vitacman.eval.flow_diagnosis import (
        flow_per_sample_csv,
        large_error_summary,
        per_sample_rows,
    )

    points, truth = door()
    turn = axis_angle_to_matrix(np.array([0.0, 1.0, 0.0]), np.radians(90.0))
    right, wrong = (flow_stats(points, f, truth, points.mean(0)) for f in (truth, truth @ turn.T))
    records = [{"sample_id": f"door_{i}/v000/part1", "category": "door",
                "joint_type": "revolute", "view_angle_deg": 30.0 + i, "flow": {"vitacman": s},
                "errors": {("centroid", "vitacman"): e}}
               for i, (s, e) in enumerate(((right, 3.0), (wrong, 95.0), (right, 120.0)))]
    records.append({**records[0], "sample_id": "door_9/v000/part1", "errors": {}})  # failed
    assert large_error_summary(records, ["vitacman", "no_normal"]) == {
        "vitacman": {"large": 2, "in_flow": 1, "bimodal": 0}}  # no estimate statistics here
    rows = flow_per_sample_csv(per_sample_rows(records, ["vitacman"])).splitlines()
    assert rows[0].startswith("sample_id,category,joint_type,view_angle_deg,open_fraction,"
                              "method,error_deg,")
    assert len(rows) == 5 and rows[2].split(",")[6] == "95.0000" and "nan" in rows[4]
    paths = write_flow_diagnosis(tmp_path, records, ["vitacman"])
    summary = paths["flow_diagnosis"].read_text()
    assert "- vitacman: 2 estimates more than 60 deg off; on 1 of them" in summary
    image = mpimg.imread(paths["flow_vs_error"])
    assert image.shape[0] > 100 and image.std() > 0.01


def test_estimate_statistics_tell_a_clean_flip_from_samples_split_both_ways():
    """opposite_share: the share of the vMF's direction samples against the truth."""
    from vitacman.eval.flow_diagnosis import estimate_stats, large_error_summary

    truth = np.array([0.0, 0.0, 1.0])
    rng = np.random.default_rng(0)
    near = truth + 0.1 * rng.standard_normal((40, 3))
    flipped = {"kappa": 30.0, "samples": -near}
    split = {"kappa": 0.5, "samples": np.concatenate([near[:20], -near[20:]])}
    assert estimate_stats(flipped, truth) == {"kappa": 30.0, "opposite_share": 1.0}
    assert estimate_stats(split, truth)["opposite_share"] == 0.5
    assert all(np.isnan(v) for v in estimate_stats({"valid": True}, truth).values())
    records = [{"flow": {"vitacman": {"mean_angle_deg": 170.0, **estimate_stats(i, truth)}},
                "errors": {("centroid", "vitacman"): 170.0}} for i in (flipped, split)]
    assert large_error_summary(records, ["vitacman"]) == {
        "vitacman": {"large": 2, "in_flow": 2, "bimodal": 1}}


def test_the_fitted_axis_lands_on_the_hinge_or_on_the_opposite_edge():
    """The door hinged on the y axis: its own flow puts the fit's axis on the hinge; the flow
    of a door hinged on its far edge (x = 0.62) on the opposite side; a tilted axis reads its
    tilt; a slider (no joint given) and a translation have no axis."""
    points, truth = door()
    hinge = (np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.3, 0.0]))
    # the flow is omega x r, a rotation to first order: the rigid fit of 0.01 rad is off by
    # second-order terms, ~1e-4 rad (a cosine ~1e-5 short of 1)
    same = flow_stats(points, truth, truth, points.mean(0), joint=hinge)
    assert same["axis_angle_deg"] == pytest.approx(0.0, abs=1e-2)
    assert same["axis_side"] == pytest.approx(1.0, abs=1e-4)
    far_edge = np.cross([0.0, -0.01, 0.0], points - [0.62, 0.0, 0.0])
    opposite = flow_stats(points, far_edge, truth, points.mean(0), joint=hinge)
    assert opposite["axis_side"] == pytest.approx(-1.0, abs=1e-4)
    tilted = np.cross(0.01 * axis_angle_to_matrix(np.array([0.0, 0.0, 1.0]), np.radians(20.0))
                      @ [0.0, 1.0, 0.0], points)
    assert flow_stats(points, tilted, truth, points.mean(0), joint=hinge)[
        "axis_angle_deg"] == pytest.approx(20.0, abs=1e-2)
    assert np.isnan(same["normal_agreement"])  # no normals given
    shifted = flow_stats(points, np.tile([0.0, 0.0, -0.003], (len(points), 1)), truth,
                         points.mean(0), joint=hinge)
    assert np.isnan(shifted["axis_side"]) and np.isnan(shifted["axis_angle_deg"])


def test_the_normal_agreement_reads_which_face_is_seen():
    """The door opens along -z: its outer face (normal -z) agrees, its inner face disagrees."""
    points, truth = door()
    outer = np.tile([0.0, 0.0, -1.0], (len(points), 1))
    assert flow_stats(points, truth, truth, points.mean(0), outer)[
        "normal_agreement"] == pytest.approx(1.0)
    assert flow_stats(points, truth, truth, points.mean(0), -outer)[
        "normal_agreement"] == pytest.approx(-1.0)


def test_the_open_fraction_counts_from_the_closed_limit():
    from vitacman.eval.flow_diagnosis import open_fraction

    assert open_fraction(0.5, np.array([0.0, 2.0])) == pytest.approx(0.25)
    assert open_fraction(-0.5, np.array([-2.0, 0.0])) == pytest.approx(0.25)  # closed at 0
    assert np.isnan(open_fraction(0.0, np.array([0.0, 0.0])))


def test_the_flip_table_puts_each_flip_in_its_cell_of_view_angle_and_joint_state():
    """Three samples at 70 deg and 0.4 open (two flipped, short and reversed), one at 30 deg
    closed (flipped), one clean: two cells, each with its counts and medians; no flip, no
    table."""
    from vitacman.eval.flow_diagnosis import flip_markdown, flip_table

    def record(view, opened, error, ratio, opposite):
        stats = {"magnitude_ratio": ratio, "normal_agreement": 0.9, "opposite_share": opposite}
        return {"view_angle_deg": view, "open_fraction": opened, "flow": {"vitacman": stats},
                "errors": {("centroid", "vitacman"): error}}

    records = [record(70.0, 0.4, 150.0, 0.3, 1.0), record(72.0, 0.45, 120.0, 0.5, 0.8),
               record(71.0, 0.35, 8.0, 0.8, 0.0), record(30.0, 0.0, 100.0, 0.6, 0.7),
               record(30.0, 0.0, 5.0, 0.9, 0.0)]
    rows = flip_table(records, ["vitacman"])
    assert [(r["view_deg"], r["open"], r["n"], r["flips"]) for r in rows] == [
        ((0.0, 45.0), (0.0, 0.15), 2, 1), ((60.0, 75.0), (0.3, 1.0), 3, 2)]
    far = rows[1]
    assert far["magnitude_ratio_flips"] == pytest.approx(0.4)
    assert far["magnitude_ratio_others"] == pytest.approx(0.8)
    assert far["opposite_share_flips"] == pytest.approx(0.9)
    assert "| vitacman | 60-75 | 0.30-1.00 | 3 | 2 | 0.40 (0.80) |" in "\n".join(
        flip_markdown(records, ["vitacman"]))
    assert flip_markdown(records[2:3], ["vitacman"]) == []
