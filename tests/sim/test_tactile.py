"""Tactile sensor model: marker pads, convex signed distance, activation, readings, the gel."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vitacman.assets.mesh import Primitive
from vitacman.sim.tactile import (
    ConvexSurface,
    GelCoupling,
    GelSettings,
    SensorSettings,
    TactileSensor,
    close_on_surface,
    pad_markers,
    rotation_vector,
)


def box_surface(size, pose=None) -> ConvexSurface:
    v, f = Primitive("box", tuple(size), np.eye(4) if pose is None else pose).mesh()
    return ConvexSurface([(v, f)])


def box_sdf(points, centre, half):
    """Analytic signed distance of an axis-aligned box."""
    q = np.abs(points - centre) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    return outside + np.minimum(q.max(-1), 0.0)


def test_pad_markers_lie_on_the_inner_finger_faces():
    s = SensorSettings()
    points, side = pad_markers(0.04, s)
    assert points.shape == (2 * s.rows * s.cols, 3)
    np.testing.assert_allclose(points[:, 1], side * 0.02)
    assert np.all(np.abs(points[:, 0]) < s.pad_width / 2)
    assert points[:, 2].max() < -s.pad_inset and points[:, 2].min() > -s.pad_inset - s.pad_height
    # a regular grid: pitch = pad size / count along both axes
    xs = np.unique(np.round(points[:, 0], 9))
    np.testing.assert_allclose(np.diff(xs), s.pad_width / s.cols)


def test_signed_distance_matches_the_box_sdf_where_a_face_is_nearest(rng):
    half = np.array([0.01, 0.02, 0.03])
    surface = box_surface(2 * half)
    inside = rng.uniform(-1, 1, (500, 3)) * half
    np.testing.assert_allclose(surface.signed_distance(inside), box_sdf(inside, 0, half),
                               atol=1e-12)
    # outside, straight off a face (the nearest feature is that face)
    axis = rng.integers(0, 3, 500)
    p = rng.uniform(-1, 1, (500, 3)) * half * 0.9
    gap = rng.uniform(0.0, 0.01, 500)
    p[np.arange(500), axis] = np.sign(rng.normal(size=500)) * (half[axis] + gap)
    np.testing.assert_allclose(surface.signed_distance(p), gap, atol=1e-12)
    # two hulls: the union's distance is the smaller one
    far = np.eye(4)
    far[0, 3] = 0.1
    both = ConvexSurface([Primitive("box", tuple(2 * half)).mesh(),
                          Primitive("box", tuple(2 * half), far).mesh()])
    q = np.array([[0.06, 0.0, 0.0], [0.09, 0.0, 0.0]])
    np.testing.assert_allclose(both.signed_distance(q), [0.03, 0.0], atol=1e-12)


def test_fingers_close_on_a_box_and_activate_its_footprint():
    s = SensorSettings(closing_step=1e-4)
    half = np.array([0.005, 0.012, 0.004])  # 10 mm long (x), 24 mm across (y), 8 mm deep (z)
    pose = np.eye(4)
    pose[2, 3] = -0.006  # box centre 6 mm behind the fingertips
    contact = close_on_surface(box_surface(2 * half, pose), np.eye(4), 0.04, s)
    assert contact.ok, contact.reason
    # each finger travels from 20 mm to the box face at 12 mm, to the search resolution
    np.testing.assert_allclose(contact.closing, 0.008, atol=s.closing_step + 1e-12)
    markers, side = pad_markers(0.04, s)
    markers[:, 1] -= side * contact.closing[0]
    touching = box_sdf(markers, pose[:3, 3], half) <= s.contact_threshold
    assert 0 < touching.sum() < len(markers)
    np.testing.assert_allclose(np.sort(contact.markers_hand, axis=0),
                               np.sort(markers[touching], axis=0), atol=1e-12)
    assert np.all(np.abs(np.abs(contact.markers_hand[:, 1]) - half[1]) <= s.closing_step)


def test_a_grasp_on_nothing_activates_no_marker():
    pose = np.eye(4)
    pose[0, 3] = 0.3
    contact = close_on_surface(box_surface([0.01, 0.01, 0.01], pose), np.eye(4), 0.04,
                               SensorSettings())
    assert not contact.ok and len(contact.markers_hand) == 0
    assert contact.reason.startswith("no activated markers")
    with pytest.raises(ValueError, match="no tactile contact"):
        TactileSensor(contact, np.eye(4), np.eye(4), 0.0, np.random.default_rng(0))


def test_readings_follow_the_handle_in_the_hand_frame(rng):
    half = np.array([0.005, 0.012, 0.004])
    pose = np.eye(4)
    pose[2, 3] = -0.006
    contact = close_on_surface(box_surface(2 * half, pose), np.eye(4), 0.04, SensorSettings())
    T_world_hand = np.eye(4)
    T_world_hand[:3, :3] = Rotation.random(random_state=1).as_matrix()
    T_world_hand[:3, 3] = [0.3, -0.2, 0.5]
    T_world_handle = T_world_hand.copy()
    sensor = TactileSensor(contact, T_world_hand, T_world_handle, 0.0, rng)
    np.testing.assert_allclose(sensor.read(T_world_hand, T_world_handle), contact.markers_hand,
                               atol=1e-12)
    # the handle moves by a small motion M in the world: markers_hand = H^-1 M H C0
    M = np.eye(4)
    M[:3, :3] = Rotation.from_rotvec([0.01, -0.02, 0.005]).as_matrix()
    M[:3, 3] = [0.001, 0.0005, -0.0008]
    moved = sensor.read(T_world_hand, M @ T_world_handle)
    expected = np.linalg.inv(T_world_hand) @ M @ T_world_hand
    np.testing.assert_allclose(moved, contact.markers_hand @ expected[:3, :3].T + expected[:3, 3],
                               atol=1e-12)
    noisy = TactileSensor(contact, T_world_hand, T_world_handle, 1e-4, rng)
    diff = noisy.read(T_world_hand, T_world_handle) - contact.markers_hand
    assert 0.7e-4 < diff.std() < 1.3e-4


def test_rotation_vector_matches_scipy(rng):
    for rotvec in [*rng.normal(size=(20, 3)), [0.0, 0.0, 0.0], [np.pi - 1e-8, 0.0, 0.0],
                   [0.0, 1e-10, 0.0]]:
        R = Rotation.from_rotvec(rotvec).as_matrix()
        np.testing.assert_allclose(Rotation.from_rotvec(rotation_vector(R)).as_matrix(), R,
                                   atol=1e-7)


def test_gel_is_a_spring_damper_at_the_contact_centre():
    s = GelSettings()
    hand = np.eye(4)
    handle = np.eye(4)
    handle[:3, 3] = [0.0, 0.0, 0.02]
    gel = GelCoupling(hand, handle, np.array([0.0, 0.0, -0.01]), s)
    moved = handle.copy()
    moved[:3, 3] += [0.0005, -0.001, 0.0]  # the handle lags: offset -(that) at the contact
    z = np.zeros(3)
    point, state = gel.wrench(hand, z, z, moved, np.array([0.0, 0.0, 0.01]), z, moved[:3, 3])
    np.testing.assert_allclose(point, [0.0005, -0.001, -0.01])
    np.testing.assert_allclose(state.force, s.stiffness * np.array([-0.0005, 0.001, 0.0])
                               + s.damping * np.array([0.0, 0.0, -0.01]))
    np.testing.assert_allclose(state.torque, 0.0, atol=1e-12)
    assert state.shear == pytest.approx(np.sqrt(1.25) * 1e-3)
    assert state.slip_reason(s) == ""
    far = moved.copy()
    far[:3, 3] += [0.004, 0.0, 0.0]
    assert gel.wrench(hand, z, z, far, z, z, far[:3, 3])[1].slip_reason(s).startswith("slip")
    twisted = handle.copy()
    twisted[:3, :3] = Rotation.from_rotvec([0.0, 0.0, 0.1]).as_matrix()
    _, t = gel.wrench(hand, z, z, twisted, z, z, twisted[:3, 3])
    np.testing.assert_allclose(t.torque, [0.0, 0.0, -0.1 * s.angular_stiffness], atol=1e-12)
