"""The object's physics for rollouts: timestep, gravity, part masses and joint resistance.

World frame = the object frame (z up, fixed root). The object's links do not collide with
each other (nothing else is in the scene; the joint limits bound the motion). Every active
joint resists motion with viscous damping (PhysX's joint drive with zero stiffness) and a
Coulomb friction, regularised as F * tanh(qvel / friction_velocity), applied as a joint force
each substep.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vitacman.sim.scene import ArticulatedScene


@dataclass(frozen=True)
class PhysicsSettings:
    """control_hz: controller rate; substeps: physics steps per control step; gravity: SAPIEN's
    9.81 m/s^2 along -z on the object's links (default off: drop-down doors would fall open
    by themselves); part_mass (kg):
    each movable part's links rescaled (mass and inertia) to this total, None keeps the
    simulator's density-based mass; damping (N m s/rad | N s/m) and friction (N m | N) per
    joint type; friction_velocity: the friction's regularisation (rad/s | m/s)."""

    control_hz: float = 50.0
    substeps: int = 10
    gravity: bool = False
    part_mass: float | None = 4.0
    revolute_damping: float = 0.5
    revolute_friction: float = 0.1
    prismatic_damping: float = 2.0
    prismatic_friction: float = 0.3
    friction_velocity: float = 0.005

    def __post_init__(self) -> None:
        if self.control_hz <= 0 or self.substeps < 1:
            raise ValueError(f"PhysicsSettings: control_hz > 0 and substeps >= 1 needed: {self}")
        if min(self.revolute_damping, self.revolute_friction, self.prismatic_damping,
               self.prismatic_friction) < 0 or self.friction_velocity <= 0:
            raise ValueError(f"PhysicsSettings: damping and friction must be >= 0: {self}")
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
        for joint, t in zip(joints, types, strict=True):
            damping = settings.prismatic_damping if t == "prismatic" else settings.revolute_damping
            joint.set_friction(0.0)
            joint.set_drive_properties(0.0, damping)
            joint.set_drive_velocity_target(0.0)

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
