import numpy as np
import pytest
from hydra.utils import instantiate

from vitacman.config import compose
from vitacman.direction import (
    FlowBot3DEstimator,
    NormalOnlyEstimator,
    OracleEstimator,
    VitacmanEstimator,
    build_estimator,
    local_transform_samples,
)
from vitacman.geometry import apply_transform, joint_direction, joint_transform


def angle_deg(a, b) -> float:
    return float(np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b)), np.dot(a, b))))


def door_scene(rng, n_side=40):
    """A 0.5 x 0.8 m door panel with a bar handle, 1.2 m in front of the camera, plus a fixed
    wall behind it. Returns points (N, 3), normals (N, 3), movable mask (N,), handle mask (N,)."""
    u, v = np.meshgrid(np.linspace(-0.25, 0.25, n_side), np.linspace(-0.4, 0.4, n_side))
    door = np.c_[u.ravel(), v.ravel(), np.full(u.size, 1.2)]
    t = np.linspace(-0.1, 0.1, 30)
    handle = np.c_[np.full(30, 0.18), t, np.full(30, 1.15)] + rng.normal(0, 1e-4, (30, 3))
    wall = np.c_[rng.uniform(-1, 1, (500, 2)), np.full(500, 1.5)]
    points = np.r_[door, handle, wall]
    normals = np.tile([0.0, 0.0, -1.0], (len(points), 1))
    movable = np.r_[np.ones(len(door) + 30, bool), np.zeros(500, bool)]
    holdable = np.r_[np.zeros(len(door), bool), np.ones(30, bool), np.zeros(500, bool)]
    return points, normals, movable, holdable


def random_joint(rng, joint_type):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    origin = rng.uniform(-0.3, 0.3, size=3) + [0, 0, 1.2]
    return axis, origin


@pytest.mark.parametrize("joint_type", ["revolute", "prismatic"])
def test_noiseless_rigid_flow_gives_the_exact_direction(rng, joint_type):
    points, normals, movable, holdable = door_scene(rng)
    estimator = VitacmanEstimator()
    for trial in range(5):
        axis, origin = random_joint(rng, joint_type)
        delta = 0.02 if joint_type == "revolute" else 0.01
        T = joint_transform(joint_type, axis, origin, delta)
        flow = np.where(movable[:, None], apply_transform(T, points) - points, 0.0)
        g = points[holdable].mean(0)
        direction, info = estimator.estimate(points, normals, movable, flow, g)
        assert info["valid"], info["reason"]
        chord = apply_transform(T, g[None])[0] - g  # the exact displacement of g under T
        assert angle_deg(direction, chord) < 1e-6, trial
        # and the instantaneous direction of the joint, to within half the perturbation
        tangent = joint_direction(joint_type, axis, origin, g)
        assert angle_deg(direction, tangent) < np.degrees(delta) / 2 + 1e-6
        assert info["n_valid"] == info["n_samples"] == movable.sum()
        assert info["kappa"] > 1e8  # all samples agree


def test_noise_spreads_the_samples_and_lowers_kappa(rng):
    points, normals, movable, holdable = door_scene(rng)
    axis, origin = np.array([0.0, 1.0, 0.0]), np.array([-0.25, 0.0, 1.2])  # hinge at the edge
    T = joint_transform("revolute", axis, origin, 0.05)
    clean = np.where(movable[:, None], apply_transform(T, points) - points, 0.0)
    g = points[holdable].mean(0)
    truth = joint_direction("revolute", axis, origin, g)
    kappas, errors = [], []
    for sigma in (1e-4, 5e-4, 2e-3):
        noisy = clean + rng.normal(0, sigma, clean.shape) * movable[:, None]
        direction, info = VitacmanEstimator().estimate(points, normals, movable, noisy, g)
        kappas.append(info["kappa"])
        errors.append(angle_deg(direction, truth))
    assert kappas[0] > kappas[1] > kappas[2]
    assert errors[0] < 5.0  # small noise: still a good direction


def test_subsampling_is_seeded(rng):
    points, normals, movable, holdable = door_scene(rng)
    T = joint_transform("revolute", [0, 1.0, 0], [-0.25, 0, 1.2], 0.05)
    flow = np.where(movable[:, None], apply_transform(T, points) - points, 0.0)
    flow = flow + rng.normal(0, 5e-4, flow.shape) * movable[:, None]
    g = points[holdable].mean(0)
    a = VitacmanEstimator(max_samples=200, seed=3).estimate(points, normals, movable, flow, g)
    b = VitacmanEstimator(max_samples=200, seed=3).estimate(points, normals, movable, flow, g)
    c = VitacmanEstimator(max_samples=200, seed=4).estimate(points, normals, movable, flow, g)
    assert a.info["n_samples"] == 200
    np.testing.assert_array_equal(a.direction, b.direction)
    assert not np.array_equal(a.direction, c.direction)
    samples = local_transform_samples(points[movable], flow[movable], k=8, max_samples=50,
                                      rng=np.random.default_rng(0))
    assert samples.R.shape == (50, 3, 3) and len(np.unique(samples.centres)) == 50


@pytest.mark.parametrize("estimator", [VitacmanEstimator(k=32), NormalOnlyEstimator(),
                                       FlowBot3DEstimator()], ids=lambda e: e.name)
def test_several_grasp_points_at_once_equal_one_at_a_time(rng, estimator):
    """estimate_many shares the local fits between grasp points; the results are those of
    separate calls, including an invalid one (a grasp point on the rotation axis)."""
    points, normals, movable, holdable = door_scene(rng)
    axis, origin = np.array([0.0, 1.0, 0.0]), np.array([-0.25, 0.0, 1.2])
    T = joint_transform("revolute", axis, origin, 0.05)
    flow = np.where(movable[:, None], apply_transform(T, points) - points, 0.0)
    flow = flow + rng.normal(0, 5e-4, flow.shape) * movable[:, None]
    grasps = [points[holdable].mean(0), points[movable].mean(0), origin]
    together = estimator.estimate_many(points, normals, movable, flow, grasps)
    for g, (direction, info) in zip(grasps, together, strict=True):
        alone = estimator.estimate(points, normals, movable, flow, g)
        np.testing.assert_array_equal(direction, alone.direction)
        assert info["valid"] == alone.info["valid"] and info["reason"] == alone.info["reason"]
    if estimator.name == "vitacman":
        assert [info["valid"] for _, info in together] == [True, True, False]


def test_a_shared_neighbour_search_gives_each_k_its_own_fits(rng):
    """Estimators at several k on one part may share one search at the largest k (its first
    k columns): exactly their own results. A search too small for k is an error."""
    from vitacman.geometry import knn_indices

    points, normals, movable, holdable = door_scene(rng)
    points = points + rng.normal(0, 1e-4, points.shape)  # no tied distances on the grid
    T = joint_transform("revolute", [0, 1.0, 0], [-0.25, 0, 1.2], 0.05)
    flow = np.where(movable[:, None], apply_transform(T, points) - points, 0.0)
    flow = flow + rng.normal(0, 5e-4, flow.shape) * movable[:, None]
    grasps = [points[holdable].mean(0), points[movable].mean(0)]
    shared = knn_indices(points[movable], 64)
    for estimator in (VitacmanEstimator(k=8), VitacmanEstimator(k=64),
                      VitacmanEstimator(k=32, max_samples=300)):
        alone = estimator.estimate_many(points, normals, movable, flow, grasps)
        with_shared = estimator.estimate_many(points, normals, movable, flow, grasps,
                                              neighbours=shared)
        for (a, info_a), (b, info_b) in zip(alone, with_shared, strict=True):
            np.testing.assert_array_equal(a, b)
            assert info_a["kappa"] == info_b["kappa"]
    with pytest.raises(ValueError, match="neighbours must be"):
        VitacmanEstimator(k=128).estimate_many(points, normals, movable, flow, grasps,
                                               neighbours=shared)


def test_normal_only_is_the_frechet_mean_of_the_normals(rng):
    points, normals, movable, _ = door_scene(rng)
    tilted = normals.copy()
    tilted[: movable.sum() // 2] = [0.0, np.sin(0.2), -np.cos(0.2)]  # half the door tilted
    direction, info = NormalOnlyEstimator().estimate(points, tilted, movable, None, points[0])
    # two equal groups: the geodesic midpoint, 0.1 rad from each
    assert info["valid"]
    np.testing.assert_allclose(direction, [0.0, np.sin(0.1), -np.cos(0.1)], atol=1e-9)
    zero = np.zeros_like(normals)
    assert not NormalOnlyEstimator().estimate(points, zero, movable, None, points[0]).valid
    with pytest.raises(ValueError, match="needs normals"):
        NormalOnlyEstimator().estimate(points, None, movable, None, points[0])


def test_flowbot3d_takes_the_largest_flow(rng):
    points, normals, movable, holdable = door_scene(rng)
    T = joint_transform("revolute", [0, 1.0, 0], [-0.25, 0, 1.2], 0.05)
    flow = np.where(movable[:, None], apply_transform(T, points) - points, 0.0)
    direction, info = FlowBot3DEstimator().estimate(points, normals, movable, flow, points[0])
    magnitude = np.linalg.norm(flow, axis=1)
    best = magnitude.argmax()
    np.testing.assert_allclose(direction, flow[best] / magnitude[best])
    np.testing.assert_allclose(info["source_point"], points[best])
    assert abs(info["source_point"][0] - 0.25) < 1e-9  # the edge farthest from the hinge


def test_oracle_is_the_same_estimator_on_ground_truth_flow(rng):
    points, normals, movable, holdable = door_scene(rng)
    T = joint_transform("prismatic", [0, 0, -1.0], [0, 0, 0], 0.01)
    flow = np.where(movable[:, None], apply_transform(T, points) - points, 0.0)
    g = points[holdable].mean(0)
    oracle = OracleEstimator().estimate(points, normals, movable, flow, g)
    ours = VitacmanEstimator().estimate(points, normals, movable, flow, g)
    np.testing.assert_array_equal(oracle.direction, ours.direction)
    assert OracleEstimator.flow_source == "ground_truth"
    assert VitacmanEstimator.flow_source == FlowBot3DEstimator.flow_source == "network"
    assert NormalOnlyEstimator.flow_source is None


def test_bad_input_errors_and_invalid_results(rng):
    points, normals, movable, holdable = door_scene(rng)
    flow = np.zeros_like(points)
    g = points[holdable].mean(0)
    est = VitacmanEstimator()
    with pytest.raises(ValueError, match="movable_mask is empty"):
        est.estimate(points, normals, np.zeros(len(points), bool), flow, g)
    one = np.zeros(len(points), bool)
    one[0] = True
    result = est.estimate(points, normals, one, flow + 0.01, g)
    assert not result.valid and "1 point" in result.info["reason"]
    assert np.all(result.direction == 0)
    nan_flow = flow.copy()
    nan_flow[5, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite flow"):
        est.estimate(points, normals, movable, nan_flow, g)
    zero = est.estimate(points, normals, movable, flow, g)
    assert not zero.valid and "zero" in zero.info["reason"]
    assert not FlowBot3DEstimator().estimate(points, normals, movable, flow, g).valid
    with pytest.raises(ValueError, match="shape"):
        est.estimate(points, normals, movable, flow[:-1], g)
    with pytest.raises(ValueError, match="grasp_point"):
        est.estimate(points, normals, movable, flow, [0.0, np.nan, 1.0])
    with pytest.raises(ValueError, match="k must be"):
        VitacmanEstimator(k=2)
    # collinear movable points: every local fit is degenerate
    line = np.zeros(len(points), bool)
    line[:40] = True  # the first row of the door: collinear
    rot = apply_transform(joint_transform("revolute", [0, 1.0, 0], [0, 0, 1], 0.1), points) - points
    degenerate = est.estimate(points, normals, line, rot, g)
    assert not degenerate.valid and "no local fit" in degenerate.info["reason"]


@pytest.mark.parametrize("method", ["vitacman", "oracle", "normal_only", "flowbot3d"])
def test_method_configs_build_working_estimators(rng, method):
    cfg = compose("eval").eval.methods[method]
    estimator = instantiate(cfg.estimator)
    assert estimator.name == cfg.name == method
    assert type(estimator) is type(build_estimator(method))
    points, normals, movable, holdable = door_scene(rng, n_side=20)
    T = joint_transform("revolute", [0, 1.0, 0], [-0.25, 0, 1.2], 0.05)
    flow = np.where(movable[:, None], apply_transform(T, points) - points, 0.0)
    direction, info = estimator.estimate(points, normals, movable, flow, points[holdable].mean(0))
    assert info["valid"] and np.linalg.norm(direction) == pytest.approx(1.0)


def test_unknown_estimator_name():
    with pytest.raises(ValueError, match="unknown direction estimator"):
        build_estimator("bogus")


def test_the_signed_variant_turns_round_only_against_the_mean_flow(rng):
    """sign_from="mean_flow": on a rigid door flow nothing changes; on a part turning about its
    middle plus a small drift, the direction at an edge points against the mean flow (the
    drift) and the variant turns it round."""
    points, normals, movable, holdable = door_scene(rng)
    T = joint_transform("revolute", [0, 1.0, 0], [-0.25, 0, 1.2], 0.05)
    flow = np.where(movable[:, None], apply_transform(T, points) - points, 0.0)
    g = points[holdable].mean(0)
    plain = VitacmanEstimator().estimate(points, normals, movable, flow, g)
    signed = VitacmanEstimator(sign_from="mean_flow").estimate(points, normals, movable,
                                                                  flow, g)
    np.testing.assert_array_equal(plain.direction, signed.direction)
    assert not signed.info["flipped"]
    centre = points[movable].mean(0)
    spin = joint_transform("revolute", [0, 1.0, 0], centre, 0.05)
    flow = np.where(movable[:, None], apply_transform(spin, points) - points, 0.0)
    flow = flow + movable[:, None] * (-1e-4 * np.sign(plain.direction[2])) * np.array([0, 0, 1.0])
    edge = points[movable][points[movable][:, 0].argmax()]
    plain = VitacmanEstimator().estimate(points, normals, movable, flow, edge)
    signed = VitacmanEstimator(sign_from="mean_flow").estimate(points, normals, movable,
                                                                  flow, edge)
    assert np.dot(plain.direction, flow[movable].mean(0)) < 0
    np.testing.assert_allclose(signed.direction, -plain.direction)
    assert signed.info["flipped"]


def test_the_normal_signed_variant_turns_a_reversed_flow_round(rng):
    """sign_from="normals": a flow that opens the door the right way is left as it is; the same
    flow reversed (a flip of the net's) points into the door's face, and the variant turns it
    round onto the plain estimate of the right flow. Without normals it is an error."""
    points, normals, movable, holdable = door_scene(rng)
    T = joint_transform("revolute", [0, 1.0, 0], [-0.25, 0, 1.2], 0.05)
    flow = np.where(movable[:, None], apply_transform(T, points) - points, 0.0)
    g = points[holdable].mean(0)
    face = normals[movable].mean(0)
    plain = VitacmanEstimator().estimate(points, normals, movable, flow, g)
    assert np.dot(plain.direction, face) > 0  # the scene's door opens out of its face
    signed = VitacmanEstimator(sign_from="normals")
    right = signed.estimate(points, normals, movable, flow, g)
    np.testing.assert_array_equal(right.direction, plain.direction)
    assert not right.info["flipped"]
    reversed_plain = VitacmanEstimator().estimate(points, normals, movable, -flow, g)
    assert np.dot(reversed_plain.direction, face) < 0
    turned = signed.estimate(points, normals, movable, -flow, g)
    assert turned.info["flipped"]
    np.testing.assert_allclose(turned.direction, -reversed_plain.direction)
    with pytest.raises(ValueError, match="needs normals"):
        signed.estimate(points, None, movable, flow, g)
    with pytest.raises(ValueError, match="sign_from must be one of"):
        VitacmanEstimator(sign_from="camera")
