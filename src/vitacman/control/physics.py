"""The object's physics for rollouts: timestep, gravity, part masses, springs and resistance.

World frame = the object frame (z up, fixed root). The object's links do not collide with
each other (nothing else is in the scene; the joint limits bound the motion). Every active
joint is a PhysX joint drive towards its closed state: a closing spring (`*_stiffness`, 0 by
default) and viscous damping. A Coulomb friction, regularised as F * tanh(qvel /
friction_velocity), is applied as a joint force each substep.

With gravity on, each revolute part is balanced against it as real drop-down oven and
dishwasher doors are sprung (`balance`):
  counterbalance  a joint force of -gravity_balance x gravity's torque about the axis each
                  substep (in closed form, A cos + B sin of the turn, where the joint's frame is
                  fixed and its part rigid; else from the part's centre of mass): at 1.0
                  the door stays where it is left at every angle (the adjustment manufacturers
                  prescribe for balance springs); below 1 it falls open, above 1 it closes by
                  itself.
  linear          a linear closing spring of gravity_balance x m g r |a x z| (m the part's mass,
                  r its centre of mass's distance from the axis a): it holds the door shut at
                  1.0, and resists more the farther it opens (m g r (q - sin q) at 1.0).
Both are zero for a vertical hinge.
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
    9.81 m/s^2 along -z on the object's links; gravity_balance and balance: how revolute parts
    are sprung against gravity (see the module; 0: a drop-down door falls open); part_mass (kg):
    each movable part's links rescaled (mass and inertia) to this total, None keeps the
    simulator's density-based mass; stiffness (N m/rad | N/m, towards the closed state),
    damping (N m s/rad | N s/m) and friction (N m | N) per joint type; friction_velocity: the
    friction's regularisation (rad/s | m/s)."""

    control_hz: float = 50.0
    substeps: int = 10
    gravity: bool = True
    gravity_balance: float = 1.0
    balance: str = "counterbalance"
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
        if self.balance not in ("counterbalance", "linear"):
            raise ValueError(f"PhysicsSettings.balance must be counterbalance or linear, got "
                             f"{self.balance!r}")
        if self.part_mass is not None and self.part_mass <= 0:
            raise ValueError(f"PhysicsSettings.part_mass must be positive or null: {self}")

    @property
    def dt(self) -> float:
        """Physics timestep (s)."""
        return 1.0 / (self.control_hz * self.substeps)


def centre_of_mass(links) -> tuple[np.ndarray, float]:
    """The links' joint centre of mass (3,) in the world frame now, and their total mass."""
    masses = np.array([link.mass for link in links], np.float64)
    coms = np.array([(link.entity_pose * link.cmass_local_pose).p for link in links],
                    np.float64)
    return masses @ coms / masses.sum(), float(masses.sum())


def gravity_torque(joint, links) -> float:
    """Gravity's torque (N m) about a joint's axis (+x of its global frame) on `links`, from
    their centre of mass in the current state."""
    T = joint.get_global_pose().to_transformation_matrix().astype(np.float64)
    com, mass = centre_of_mass(links)
    return float(T[:3, 0] @ np.cross(com - T[:3, 3], [0.0, 0.0, -GRAVITY * mass]))


def _fixed_to(link, ancestor) -> bool:
    """Whether `link` moves rigidly with `ancestor` (None: with the fixed root): every joint on
    the way up to it is fixed."""
    while link is not ancestor:
        if link.get_parent() is None:
            return ancestor is None
        if link.get_joint().type != "fixed":
            return False
        link = link.get_parent()
    return True


def _gravity_harmonics(joint, links) -> tuple[float, float]:
    """(A, B) with gravity's torque about a revolute joint = A cos(dq) + B sin(dq), dq the joint
    position's change since now, for a joint whose frame is fixed in the world and whose links
    turn rigidly with it: the centre of mass c (relative to the axis point) keeps its component
    along the axis a and turns the rest, c_perp, towards a x c_perp."""
    T = joint.get_global_pose().to_transformation_matrix().astype(np.float64)
    a, origin = T[:3, 0], T[:3, 3]
    com, mass = centre_of_mass(links)
    c = com - origin
    c_perp = c - (c @ a) * a
    weight = np.array([0.0, 0.0, -GRAVITY * mass])
    return (float(a @ np.cross(c_perp, weight)),
            float(a @ np.cross(np.cross(a, c_perp), weight)))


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
        balanced = settings.gravity and settings.gravity_balance > 0
        #: (active joint index, joint, links) of the counterbalanced revolute parts whose torque
        #: comes from their centre of mass each step; `harmonic`: those in closed form
        self._counterbalanced, harmonic = [], []
        self.stiffness = {}
        for i, (joint, t) in enumerate(zip(joints, types, strict=True)):
            if t == "prismatic":
                stiffness, damping = settings.prismatic_stiffness, settings.prismatic_damping
            else:
                stiffness, damping = settings.revolute_stiffness, settings.revolute_damping
                if balanced and joint.name in parts and settings.balance == "linear":
                    stiffness += settings.gravity_balance * self.gravity_gradient(joint,
                                                                                  parts[joint.name])
                elif balanced and joint.name in parts:
                    # a joint in a fixed frame whose part turns rigidly: gravity's torque in
                    # closed form (A cos + B sin of the turn); else from the centre of mass
                    links = [scene.links[n] for n in parts[joint.name].links]
                    rigid = _fixed_to(joint.get_parent_link(), None) and all(
                        _fixed_to(link, joint.get_child_link()) for link in links)
                    (harmonic if rigid else self._counterbalanced).append((i, joint, links))
            self.stiffness[joint.name] = stiffness
            joint.set_friction(0.0)
            joint.set_drive_properties(stiffness, damping)
            joint.set_drive_target(float(closed.get(joint.name, 0.0)))
            joint.set_drive_velocity_target(0.0)
        qpos = scene.articulation.get_qpos().astype(np.float64)
        self._harmonic_index = np.array([i for i, _, _ in harmonic], int)
        self._harmonic_q0 = qpos[self._harmonic_index]
        self._harmonic_ab = np.array([_gravity_harmonics(j, links) for _, j, links in harmonic],
                                     np.float64).reshape(-1, 2)

    def gravity_gradient(self, joint, part) -> float:
        """m g r |a x z| (N m/rad): the steepest slope of gravity's torque about a revolute
        joint's axis a (world frame) as the part turns; r: the part's centre of mass's distance
        from the axis (the same in every joint state)."""
        T = joint.get_global_pose().to_transformation_matrix().astype(np.float64)
        axis, origin = T[:3, 0], T[:3, 3]
        com, mass = centre_of_mass([self.scene.links[name] for name in part.links])
        offset = com - origin
        r = np.linalg.norm(offset - (offset @ axis) * axis)
        return float(mass * GRAVITY * r * np.linalg.norm(np.cross(axis, [0, 0, 1.0])))

    def gravity_torques(self) -> np.ndarray:
        """(J,) gravity's generalised force on each active joint (N m about +q), counterbalanced
        joints only (zero elsewhere), in the current state."""
        tau = np.zeros(len(self._friction))
        if len(self._harmonic_index):
            dq = self.scene.articulation.get_qpos().astype(np.float64)[self._harmonic_index]
            dq -= self._harmonic_q0
            tau[self._harmonic_index] = (self._harmonic_ab[:, 0] * np.cos(dq)
                                         + self._harmonic_ab[:, 1] * np.sin(dq))
        for i, joint, links in self._counterbalanced:
            tau[i] = gravity_torque(joint, links)
        return tau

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
        qf = -self._friction * np.tanh(qvel / self.settings.friction_velocity)
        if self._counterbalanced or len(self._harmonic_index):
            qf -= self.settings.gravity_balance * self.gravity_torques()
        art.set_qf(qf.astype(np.float32))
        self.scene.scene.step()
