"""Controllers on synthetic marker readings: Kabsch correction, state switching, the oracle."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vitacman.control import OracleController, TacManController, TacManSettings
from vitacman.sim.tactile import SensorSettings, pad_markers


def hand_pose(rotvec, t):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = t
    return T


@pytest.fixture
def reference():
    """Activated markers of both pads (a strip of rows on each), hand frame."""
    markers, _ = pad_markers(0.03, SensorSettings())
    return markers[np.abs(markers[:, 2] + 0.01) < 0.004]


def test_kabsch_correction_recovers_a_known_hand_offset(reference, rng):
    settings = TacManSettings(max_recover_step=1.0)
    T_world_hand = hand_pose([0.2, -0.4, 1.0], [0.5, 0.1, 0.8])
    T_world_handle = hand_pose([0.1, 0.3, -0.2], [0.52, 0.09, 0.79])
    T_hand_handle0 = np.linalg.inv(T_world_hand) @ T_world_handle
    markers_handle = (reference - T_hand_handle0[:3, 3]) @ T_hand_handle0[:3, :3]
    # the hand drifted by a known offset D (hand frame) while the handle stayed
    D = hand_pose([0.01, -0.02, 0.015], [0.0008, -0.0005, 0.0011])
    drifted = T_world_hand @ D
    T = np.linalg.inv(drifted) @ T_world_handle
    reading = markers_handle @ T[:3, :3].T + T[:3, 3] + rng.normal(0, 1e-6, reference.shape)
    ctrl = TacManController(reference, drifted, [1.0, 0.0, 0.0], settings)
    T_delta = ctrl.correction(reading)
    expected = np.linalg.inv(D)  # 1 um noise over a ~3 cm marker spread: ~1e-4 rad, ~1 um
    np.testing.assert_allclose(T_delta[:3, :3], expected[:3, :3], atol=1e-4)
    np.testing.assert_allclose(T_delta[:3, 3], expected[:3, 3], atol=3e-6)
    # applied to the hand, it restores the reference contact
    restored = drifted @ T_delta
    np.testing.assert_allclose(restored[:3, 3], T_world_hand[:3, 3], atol=3e-6)
    np.testing.assert_allclose(restored[:3, :3], T_world_hand[:3, :3], atol=1e-4)


def test_recovery_steps_are_capped_and_the_state_switches_at_the_thresholds(reference):
    s = TacManSettings()
    ctrl = TacManController(reference, np.eye(4), [1.0, 0.0, 0.0], s)
    T = ctrl.step(reference).copy()
    assert ctrl.mode == "execute" and ctrl.recoveries == 0
    np.testing.assert_allclose(T[:3, 3], [s.step, 0.0, 0.0])
    shifted = reference + [0.0, 0.0, 3e-3]  # 3 mm shear: recover, at most max_recover_step
    before = ctrl.T[:3, 3].copy()
    ctrl.step(shifted)
    assert ctrl.mode == "recover" and ctrl.recoveries == 1
    np.testing.assert_allclose(np.linalg.norm(ctrl.T[:3, 3] - before), s.max_recover_step)
    ctrl.step(reference + [0.0, 0.0, 0.3e-3])  # below the threshold, above 0.6 of it: recover
    assert ctrl.mode == "recover"
    ctrl.step(reference + [0.0, 0.0, 0.2e-3])  # below 0.6 x 0.4 mm: execute
    assert ctrl.mode == "execute"
    # the new direction is the cycle's net motion (mostly along z here)
    net = ctrl.T[:3, 3] - before
    assert net[2] > 0 and ctrl.direction_world[2] > 0.9


def test_a_hand_that_does_not_progress_is_stuck(reference):
    s = TacManSettings(stuck_window=20, stuck_distance=1e-3)
    ctrl = TacManController(reference, np.eye(4), [1.0, 0.0, 0.0], s)
    # a handle that cannot move (rigid gel, joint locked): the markers shift by the hand's
    # own displacement; execute and recover cycle on the spot
    for _ in range(60):
        ctrl.step(reference - ctrl.T[:3, :3].T @ ctrl.T[:3, 3])
        if ctrl.failure:
            break
    assert ctrl.failure.startswith("stuck") and ctrl.recoveries >= 3
    assert np.linalg.norm(ctrl.T[:3, 3]) < 1e-3


def test_oracle_follows_the_revolute_joint_arc():
    axis, origin = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.5, 0.0])
    T0 = hand_pose([0.0, 0.0, 0.0], [-0.05, 0.1, 0.3])  # 0.4 m from the axis
    ctrl = OracleController(T0, "revolute", axis, origin, sign=-1.0, step=1e-3)
    for _ in range(100):
        T = ctrl.step(np.zeros((0, 3)))
    angle = -100 * 1e-3 / np.hypot(-0.05, 0.4)
    expected = Rotation.from_rotvec(axis * angle).as_matrix()
    np.testing.assert_allclose(T[:3, :3], expected, atol=1e-4)
    np.testing.assert_allclose(T[:3, 3], expected @ (T0[:3, 3] - origin) + origin, atol=1e-5)
