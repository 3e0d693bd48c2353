"""The object's physics for rollouts: timestep, gravity, part masses, springs and resistance.

World frame = the object frame (z up, fixed root). The object's links do not collide with
each other (nothing else is in the scene; the joint limits bound the motion). Every active
joint is a PhysX joint drive towards its closed state: a closing spring (stiffness) and viscous
damping. A revolute joint's spring is `revolute_stiffness` plus, with gravity on,
`gravity_balance` times the steepest gradient of gravity's torque about its axis,
m g r |a x z| (m the part's mass, r its centre of mass's distance from the axis, a the axis):
the spring that keeps a drop-down oven or dishwasher door shut, as real ones are sprung; it is
zero for a vertical hinge. A Coulomb friction, regularised as F * tanh(qvel /
friction_velocity), is applied as a joint force each substep.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vitacman.sim.sampling import closed_state
from vitacman.sim.scene import ArticulatedScene

GRAVITY = 9.81  # m/s^2, SAPIEN's default, along -z


@dataclass(frozen=True)
class PhysicsSettings:
    """control_hz: controller rate; substeps: physics steps per control step; gravity: SAPIEN's
    9.81 m/s^2 along -z on the object's links; gravity_balance: the closing spring of a
    revolute joint against gravity, in units of gravity's steepest torque gradient (> 1 holds a
    drop-down door shut; 0: it falls open by itself); part_mass (kg):
    each movable part's links rescaled (mass and inertia) to this total, None keeps the
    simulator's density-based mass; stiffness (N m/rad | N/m, towards the closed state),
    damping (N m s/rad | N s/m) and friction (N m | N) per joint type; friction_velocity: the
    friction's regularisation (rad/s | m/s)."""

    control_hz: float = 50.0
    substeps: int = 10
    gravity: bool = True
    gravity_balance: float = 1.0
    part_mass: float | None = 4.0
    revolute_stiffness: float = 0.0
    prismatic_stiffness: float = 0.0
    revolute_damping: float = 0.5
    revolute_friction: float = 0.1
    prismatic_damping: float = 2.0
    prismatic_friction: float = 0.3
    friction_velocity: float = 0.005

    def __post_init__(self) -> None:
        if self.control_hz <= 0 or self.substeps < 1:
            raise ValueError(f"PhysicsSettings: control_hz > 0 and substeps >= 1 needed: {self}")
        if min(self.revolute_damping, self.revolute_friction, self.prismatic_damping,
               self.prismatic_friction, self.revolute_stiffness, self.prismatic_stiffness,
               self.gravity_balance) < 0 or self.friction_velocity <= 0:
            raise ValueError(f"PhysicsSettings: stiffness, gravity_balance, damping and "
                             f"friction must be >= 0: {self}")
        if self.part_mass is not None and self.part_mass <= 0:
            raise ValueError(f"PhysicsSettings.part_mass must be positive or null: {self}")

    @property
    def dt(self) -> float:
        """Physics timestep (s)."""
        return 1.0 / (self.control_hz * self.substeps)


class ObjectPhysics:
    """Applies PhysicsSettings to an ArticulatedScene and steps it."""

    def __init__(self, scene: ArticulatedScene, settings: PhysicsSettings) -> None:
        self.scene = scene
        self.settings = settings
        scene.scene.set_timestep(settings.dt)
        for link in scene.links.values():
            link.disable_gravity = not settings.gravity
            for shape in link.collision_shapes:
                shape.set_collision_groups([0, 0, 0, 0])
        if settings.part_mass is not None:
            for part in scene.model.movable_parts:
                links = [scene.links[name] for name in part.links]
                total = sum(link.mass for link in links)
                for link in links:
                    ratio = settings.part_mass / total
                    link.set_mass(link.mass * ratio)
                    link.set_inertia(np.asarray(link.inertia, np.float32) * ratio)
        joints = scene.articulation.get_active_joints()
        types = [j.type for j in joints]
        self._friction = np.array([settings.prismatic_friction if t == "prismatic"
                                   else settings.revolute_friction for t in types])
        parts = {p.joint_name: p for p in scene.model.movable_parts}
        closed = dict(zip((p.joint_name for p in scene.model.movable_parts),
                          closed_state(scene.model), strict=True))
        self.stiffness = {}
        for joint, t in zip(joints, types, strict=True):
            if t == "prismatic":
                stiffness, damping = settings.prismatic_stiffness, settings.prismatic_damping
            else:
                stiffness, damping = settings.revolute_stiffness, settings.revolute_damping
                if settings.gravity and joint.name in parts:
                    stiffness += settings.gravity_balance * self.gravity_gradient(joint,
                                                                                  parts[joint.name])
            self.stiffness[joint.name] = stiffness
            joint.set_friction(0.0)
            joint.set_drive_properties(stiffness, damping)
            joint.set_drive_target(float(closed.get(joint.name, 0.0)))
            joint.set_drive_velocity_target(0.0)

    def gravity_gradient(self, joint, part) -> float:
        """m g r |a x z| (N m/rad): the steepest slope of gravity's torque about a revolute
        joint's axis a (world frame) as the part turns; r: the part's centre of mass's distance
        from the axis (the same in every joint state)."""
        T = joint.get_global_pose().to_transformation_matrix().astype(np.float64)
        axis, origin = T[:3, 0], T[:3, 3]
        links = [self.scene.links[name] for name in part.links]
        masses = np.array([link.mass for link in links], np.float64)
        coms = np.array([(link.entity_pose * link.cmass_local_pose).p for link in links],
                        np.float64)
        offset = masses @ coms / masses.sum() - origin
        r = np.linalg.norm(offset - (offset @ axis) * axis)
        return float(masses.sum() * GRAVITY * r * np.linalg.norm(np.cross(axis, [0, 0, 1.0])))

    def reset(self, qpos: np.ndarray) -> None:
        """Joint state (K,) in part order, at rest."""
        self.scene.set_qpos(qpos)
        art = self.scene.articulation
        art.set_qvel(np.zeros(art.dof, np.float32))
        art.set_qf(np.zeros(art.dof, np.float32))

    def step(self) -> None:
        """One physics step with the joint friction of the current velocities."""
        art = self.scene.articulation
        qvel = art.get_qvel().astype(np.float64)
        art.set_qf((-self._friction * np.tanh(qvel / self.settings.friction_velocity))
                   .astype(np.float32))
        self.scene.scene.step()
