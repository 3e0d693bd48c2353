"""Rollouts in SAPIEN with gravity on: Tac-Man opens a side-hinged door, a drop-down door and a
drawer from a 45 deg-off direction where open-loop execution slips; open loop opens the drawer
from the exact direction; the drop-down door is held shut by its spring and falls open without
it; a grasp on nothing fails at once."""

import numpy as np
import pytest

from vitacman.geometry import axis_angle_to_matrix, joint_direction

STEP = {"step": 5e-4}  # the top of Tac-Man's 0.1-0.5 mm range keeps the rollouts short


@pytest.fixture(scope="module")
def worlds(renderer, tmp_path_factory):
    """A microwave (side hinge, r ~ 0.5 m), an oven (drop-down door, part 1) and a chest of
    drawers (prismatic), closed, gravity on."""
    from vitacman.assets.catalog import procedural_catalog
    from vitacman.assets.index import read_index
    from vitacman.control import RolloutConfig, RolloutWorld
    from vitacman.eval.rollout import joint_kind

    result = procedural_catalog(tmp_path_factory.mktemp("rollout"),
                                ["microwave", "oven", "storage_furniture"])
    config = RolloutConfig(controllers={"tacman": STEP, "open_loop": STEP, "oracle": STEP})
    assert config.physics.gravity and config.physics.gravity_balance >= 1.0
    models = {e.model.category: e.model for e in read_index(result.index_json)}
    assert joint_kind(models["microwave"].part(1)) == "side_hinge"
    assert joint_kind(models["oven"].part(1)) == "flap"
    assert models["storage_furniture"].joint_types[0] == "prismatic"
    return {"door": RolloutWorld(models["microwave"], config),
            "drop_down": RolloutWorld(models["oven"], config),
            "drawer": RolloutWorld(models["storage_furniture"], config)}


def grasp_and_truth(world):
    from vitacman.control import handle_grasp
    from vitacman.perception.gripper import GripperModel
    from vitacman.sim import closed_state, opening_step

    model = world.model
    world.physics.reset(closed_state(model))
    grasp = handle_grasp(world.scene, 1, GripperModel())
    assert grasp.reason == ""
    part = model.part(1)
    sign, _ = opening_step(float(closed_state(model)[0]), part.lower, part.upper, np.inf)
    joint = world.joint_world(1, sign)
    truth = joint_direction(part.joint_type, joint["axis"], joint["origin"],
                            grasp.T_world_hand[:3, 3], sign)
    return grasp, truth


def off_by(truth, angle_deg):
    """The truth tilted by angle_deg out of the horizontal plane."""
    axis = np.cross(truth, [0.0, 0.0, 1.0])
    return axis_angle_to_matrix(axis / np.linalg.norm(axis), np.deg2rad(angle_deg)) @ truth


@pytest.mark.parametrize("kind", ["door", "drop_down", "drawer"])
def test_tacman_opens_from_45_deg_off_where_open_loop_slips(worlds, kind):
    from vitacman.control import run_rollout

    world = worlds[kind]
    grasp, truth = grasp_and_truth(world)
    results = {}
    for controller, angle in [("tacman", 0.0), ("tacman", 45.0), ("open_loop", 45.0)]:
        r = run_rollout(world, 1, grasp.T_world_hand, grasp.width, off_by(truth, angle),
                        controller)
        results[controller, angle] = r
        assert r.initial_error_deg == pytest.approx(angle, abs=1.5)  # vs the contact centre
    for angle in (0.0, 45.0):
        r = results["tacman", angle]
        assert r.success, r.reason
        assert r.opening >= r.target and r.max_shear < world.config.gel.max_shear
        assert r.markers >= world.config.sensor.min_markers
    assert results["tacman", 45.0].recoveries > 0  # the direction was corrected by touch
    # the controller's final direction follows the joint: the part opened by the target
    target = world.config.success.target(world.model.part(1).joint_type,
                                         abs(world.model.part(1).upper
                                             - world.model.part(1).lower))
    assert results["tacman", 45.0].target == pytest.approx(target)
    failed = results["open_loop", 45.0]
    assert not failed.success and failed.reason.startswith(("slip", "stuck"))
    assert failed.opening < 0.2 * failed.target


def test_open_loop_opens_the_drawer_from_the_exact_direction(worlds):
    from vitacman.control import run_rollout

    grasp, truth = grasp_and_truth(worlds["drawer"])
    r = run_rollout(worlds["drawer"], 1, grasp.T_world_hand, grasp.width, truth, "open_loop")
    assert r.success, r.reason
    assert r.initial_error_deg < 1.0 and r.opening >= r.target


@pytest.mark.parametrize("balance", ["counterbalance", "linear"])
def test_the_drop_down_door_is_held_by_its_spring_and_falls_without(worlds, balance):
    """Left ajar by 3 deg for 1 s: sprung either way it does not open further (within 0.3
    deg); without a spring it falls open."""
    from vitacman.control import RolloutConfig, RolloutWorld
    from vitacman.control.physics import PhysicsSettings
    from vitacman.sim import closed_state

    model = worlds["drop_down"].model
    part = model.part(1)
    sign = 1.0 if abs(part.upper) >= abs(part.lower) else -1.0
    opened = {}
    for strength in (1.0, 0.0):
        world = RolloutWorld(model, RolloutConfig(physics=PhysicsSettings(
            gravity=True, gravity_balance=strength, balance=balance)))
        q = closed_state(model)
        q[0] += sign * 0.05
        world.physics.reset(q)
        for _ in range(500):
            world.physics.step()
        opened[strength] = sign * (world.part_qpos(1) - closed_state(model)[0])
    assert opened[1.0] < 0.055 and opened[0.0] > 0.5, opened


def test_closed_form_counterbalance_equals_the_centre_of_mass_torque(worlds):
    """The drop-down door's counterbalance (A cos + B sin of its turn) is gravity's torque from
    its links' centre of mass at every state of its range, to float32 pose precision."""
    from vitacman.control import RolloutConfig, RolloutWorld
    from vitacman.control.physics import gravity_torque
    from vitacman.sim import closed_state

    model = worlds["drop_down"].model
    physics = RolloutWorld(model, RolloutConfig()).physics
    joints = physics.scene.articulation.get_active_joints()
    i = [j.name for j in joints].index(model.part(1).joint_name)
    assert list(physics._harmonic_index) == [i] and not physics._counterbalanced
    links = [physics.scene.links[n] for n in model.part(1).links]
    scale = float(np.hypot(*physics._harmonic_ab[0]))
    assert scale > 0.5  # a heavy flap: N m
    for q in np.linspace(model.part(1).lower, model.part(1).upper, 7):
        state = closed_state(model)
        state[0] = q
        physics.reset(state)
        assert physics.gravity_torques()[i] == pytest.approx(gravity_torque(joints[i], links),
                                                             abs=1e-5 * scale)


def test_oracle_follows_the_drawer(worlds):
    from vitacman.control import run_rollout

    grasp, truth = grasp_and_truth(worlds["drawer"])
    r = run_rollout(worlds["drawer"], 1, grasp.T_world_hand, grasp.width, -truth, "oracle")
    assert r.success, r.reason  # the oracle ignores the (here reversed) initial direction
    assert r.initial_error_deg == pytest.approx(180.0, abs=1e-3)


def test_a_grasp_on_nothing_fails_at_once(worlds):
    from vitacman.control import run_rollout

    grasp, truth = grasp_and_truth(worlds["drawer"])
    T = grasp.T_world_hand.copy()
    T[:3, 3] -= 0.2 * T[:3, 2]  # 20 cm back along the approach: the pads close on air
    r = run_rollout(worlds["drawer"], 1, T, grasp.width, truth, "tacman")
    assert not r.success and r.steps == 0 and r.markers == 0
    assert r.reason.startswith("no activated markers")
    assert r.wall_time < 1.0
