"""Benchmark: the Tac-Man controller step, rollouts per minute, simulated vs wall time.

Controller steps run on synthetic marker readings (an execute tick, and a recover tick with
its Kabsch fit on the activated markers of both pads); the reference measured in the same
run is the 20 ms control period at 50 Hz. Rollouts: Tac-Man on a generated chest of drawers
and a microwave door (ground-truth handle grasp, direction 30 deg off the truth), in a
temporary folder; the reference for their speed is real time (sim time / wall time).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from _common import make_index
from vitacman.assets.index import read_index
from vitacman.control import (
    RolloutConfig,
    RolloutWorld,
    TacManController,
    TacManSettings,
    handle_grasp,
    run_rollout,
)
from vitacman.geometry import axis_angle_to_matrix, joint_direction
from vitacman.perception.gripper import GripperModel
from vitacman.sim import closed_state, opening_step
from vitacman.sim.tactile import SensorSettings, pad_markers


def controller_step_seconds(repeats: int = 300) -> tuple[float, float, int]:
    """(execute tick, recover tick) seconds and the number of activated markers."""
    markers, _ = pad_markers(0.03, SensorSettings())
    reference = markers[np.abs(markers[:, 2] + 0.01) < 0.004]
    ctrl = TacManController(reference, np.eye(4), [1.0, 0.0, 0.0], TacManSettings())
    start = time.perf_counter()
    for _ in range(repeats):
        ctrl.mode = "execute"
        ctrl.step(reference)
    execute = (time.perf_counter() - start) / repeats
    shifted = reference + [2e-4, 0.0, 6e-4]
    start = time.perf_counter()
    for _ in range(repeats):
        ctrl.mode = "recover"
        ctrl.step(shifted)
    return execute, (time.perf_counter() - start) / repeats, len(reference)


def counterbalance_seconds(model, repeats: int = 2000) -> tuple[float, float, float]:
    """(closed-form counterbalance, the centre-of-mass torque it replaces, one bare physics
    step) seconds on a drop-down door."""
    from vitacman.control.physics import gravity_torque

    physics = RolloutWorld(model, RolloutConfig()).physics
    physics.reset(closed_state(model))
    joint = physics.scene.articulation.get_active_joints()[int(physics._harmonic_index[0])]
    links = [physics.scene.links[n] for n in model.part(1).links]
    timings = []
    for call in (physics.gravity_torques, lambda: gravity_torque(joint, links),
                 physics.scene.scene.step):
        start = time.perf_counter()
        for _ in range(repeats):
            call()
        timings.append((time.perf_counter() - start) / repeats)
    return tuple(timings)


def main() -> None:
    execute, recover, n = controller_step_seconds()
    period = 1.0 / 50.0
    print(f"controller step ({n} markers): execute {execute * 1e3:.3f} ms "
          f"({execute / period:.4f}x the 20 ms period), recover with Kabsch "
          f"{recover * 1e3:.3f} ms ({recover / period:.4f}x)")
    with tempfile.TemporaryDirectory() as tmp:
        oven = read_index(make_index(Path(tmp) / "oven", ["oven"], 1))[0].model
        closed, com, step = counterbalance_seconds(oven)
        print(f"counterbalance of a drop-down door per substep: closed form {closed * 1e6:.0f} us, "
              f"from the centre of mass {com * 1e6:.0f} us ({com / closed:.1f}x; reference: "
              f"one bare PhysX step {step * 1e6:.0f} us)")
        index = make_index(Path(tmp) / "assets", ["storage_furniture", "microwave"], 1)
        config = RolloutConfig()
        sim, wall, count = 0.0, 0.0, 0
        for entry in read_index(index):
            world = RolloutWorld(entry.model, config)
            world.physics.reset(closed_state(entry.model))
            part = entry.model.part(1)
            grasp = handle_grasp(world.scene, 1, GripperModel())
            sign, _ = opening_step(float(closed_state(entry.model)[0]), part.lower, part.upper,
                                   np.inf)
            joint = world.joint_world(1, sign)
            truth = joint_direction(part.joint_type, joint["axis"], joint["origin"],
                                    grasp.T_world_hand[:3, 3], sign)
            axis = np.cross(truth, [0.0, 0.0, 1.0])
            d = axis_angle_to_matrix(axis / np.linalg.norm(axis), np.deg2rad(30.0)) @ truth
            r = run_rollout(world, 1, grasp.T_world_hand, grasp.width, d, "tacman", config)
            print(f"  {entry.model.object_id} ({part.joint_type}): success {r.success}, "
                  f"{r.steps} ticks, {r.recoveries} recoveries, sim {r.sim_time:.1f} s, "
                  f"wall {r.wall_time:.1f} s ({r.sim_time / r.wall_time:.2f}x real time)")
            sim, wall, count = sim + r.sim_time, wall + r.wall_time, count + 1
        print(f"rollouts: {60.0 * count / wall:.1f} per minute on this CPU; simulated / wall "
              f"time {sim / wall:.2f}x (reference: real time = 1x); "
              f"{wall / (sim * 50.0) * 1e3:.2f} ms per 50 Hz tick with "
              f"{config.physics.substeps} substeps")


if __name__ == "__main__":
    main()
