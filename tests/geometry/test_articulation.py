import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vitacman.geometry import (
    apply_transform,
    axis_angle_to_matrix,
    closed_limit,
    direction_at_point,
    invert_transform,
    joint_direction,
    joint_transform,
    make_transform,
)


def test_axis_angle_matches_scipy(rng):
    axes = rng.normal(size=(50, 3))
    angles = rng.uniform(-3, 3, size=50)
    unit = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    ref = Rotation.from_rotvec(unit * angles[:, None]).as_matrix()
    np.testing.assert_allclose(axis_angle_to_matrix(axes, angles), ref, atol=1e-12)


def test_transform_inverse_and_apply(rng):
    R = Rotation.random(10, random_state=0).as_matrix()
    T = make_transform(R, rng.normal(size=(10, 3)))
    np.testing.assert_allclose(invert_transform(T) @ T, np.broadcast_to(np.eye(4), T.shape),
                               atol=1e-12)
    p = rng.normal(size=(10, 7, 3))
    back = apply_transform(invert_transform(T), apply_transform(T, p))
    np.testing.assert_allclose(back, p, atol=1e-12)


def test_revolute_joint_fixes_its_axis_and_turns_about_it(rng):
    axis, origin = np.array([0.0, 0.0, 2.0]), np.array([0.3, -0.1, 1.0])
    T = joint_transform("revolute", axis, origin, np.pi / 2)
    on_axis = origin + np.array([[0, 0, 0.5], [0, 0, -1.0]])
    np.testing.assert_allclose(apply_transform(T, on_axis), on_axis, atol=1e-12)
    p = origin + np.array([[1.0, 0, 0]])
    np.testing.assert_allclose(apply_transform(T, p), origin + [[0, 1.0, 0]], atol=1e-12)


def test_joint_direction_is_the_derivative_of_the_motion(rng):
    for joint_type in ("revolute", "prismatic"):
        axis, origin = rng.normal(size=3), rng.normal(size=3)
        g = rng.normal(size=3)
        for sign in (1.0, -1.0):
            eps = 1e-7
            T = joint_transform(joint_type, axis, origin, sign * eps)
            d_fd, ok = direction_at_point(T[:3, :3], T[:3, 3], g)
            assert ok
            np.testing.assert_allclose(joint_direction(joint_type, axis, origin, g, sign), d_fd,
                                       atol=1e-6)


def test_direction_at_point_batched_and_invalid(rng):
    R = Rotation.random(5, random_state=1).as_matrix()
    t = rng.normal(size=(5, 3))
    g = rng.normal(size=3)
    d, ok = direction_at_point(R, t, g)
    disp = np.einsum("bij,j->bi", R, g) - g + t
    np.testing.assert_allclose(d, disp / np.linalg.norm(disp, axis=1, keepdims=True))
    assert ok.all()
    # the identity moves nothing; a point on a rotation axis does not move
    d0, ok0 = direction_at_point(np.eye(3), np.zeros(3), g)
    assert not ok0 and np.all(d0 == 0)
    T = joint_transform("revolute", [0, 1.0, 0], [0.2, 0, 0], 0.3)
    _, ok_axis = direction_at_point(T[:3, :3], T[:3, 3], np.array([0.2, 5.0, 0]))
    assert not ok_axis
    assert np.all(joint_direction("revolute", [0, 1.0, 0], [0.2, 0, 0], [0.2, 5.0, 0]) == 0)


def test_unknown_joint_type():
    with pytest.raises(ValueError, match="joint type"):
        joint_transform("continuous", [0, 0, 1.0], [0, 0, 0], 0.1)


def test_closed_limit_is_the_limit_nearer_zero_per_joint():
    lower = np.array([0.0, -1.5, -0.4, -0.3])
    upper = np.array([1.2, 0.0, 0.0, 0.5])
    np.testing.assert_array_equal(closed_limit(lower, upper), [0.0, 0.0, 0.0, -0.3])
    assert closed_limit(0.2, 0.9) == 0.2  # an open-only range closes at its near end
