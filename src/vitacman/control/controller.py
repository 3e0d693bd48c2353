"""Hand controllers for rollouts: Tac-Man's contact regulation and two baselines.

Every controller maps, once per control tick, the tactile reading (activated markers (M, 3)
in the hand frame) and the current hand target T_world_hand (4, 4; world = object frame) to
the next hand target. `failure` is set ("" otherwise) when the controller itself gives up.

- `TacManController` (Tac-Man, Zhao et al. 2024): *execute* advances the hand by `step` along
  the current direction, which is kept in the hand frame (so recovery rotations turn it);
  when the mean marker displacement from the reference exceeds `recover_threshold` it
  switches to *recover*: the Kabsch transform T_delta from the reference markers to the
  current ones (C_t = T_delta C_0) is applied to the hand, T_world_hand <- T_world_hand
  T_delta (at most `max_recover_step` of translation per tick), until the displacement falls
  below `execute_ratio` x the threshold. Back in execute, the direction becomes the hand's
  net motion over the last execute + recover cycle (the way the object actually moved)
  when that motion is at least `min_update`. Stuck: the hand moved less than
  `stuck_distance` over the last `stuck_window` ticks.
- `OpenLoopController`: straight-line motion along the initial direction, no feedback.
- `OracleController`: moves the hand with the true joint (ground-truth axis and origin),
  `step` of arc length per tick at the hand.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from vitacman.geometry import axis_angle_to_matrix, joint_transform, rigid_fit
from vitacman.sim.tactile import rotation_vector


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    n = float(np.linalg.norm(v))
    if not np.isfinite(n) or n < 1e-12:
        raise ValueError(f"a direction must be a non-zero finite vector, got {v}")
    return v / n


@dataclass(frozen=True)
class TacManSettings:
    """Published defaults: recover above 0.4 mm mean marker displacement, execute again
    below 0.6 of that, 0.1-0.5 mm steps (metres here)."""

    step: float = 3e-4
    recover_threshold: float = 4e-4
    execute_ratio: float = 0.6
    max_recover_step: float = 1e-3
    min_update: float = 1e-4
    stuck_window: int = 100
    stuck_distance: float = 5e-3

    def __post_init__(self) -> None:
        if not 0 < self.execute_ratio < 1 or min(self.step, self.recover_threshold,
                                                  self.max_recover_step) <= 0:
            raise ValueError(f"TacManSettings: bad thresholds or steps: {self}")
        if self.stuck_window < 2 or self.stuck_distance <= 0 or self.min_update < 0:
            raise ValueError(f"TacManSettings: bad stuck detection: {self}")


class TacManController:
    """Tac-Man's execute / recover state machine on the activated markers."""

    name = "tacman"

    def __init__(self, reference_markers: np.ndarray, T_world_hand: np.ndarray,
                 direction_world: np.ndarray, settings: TacManSettings) -> None:
        self.settings = settings
        self.reference = np.asarray(reference_markers, np.float64)
        self.T = np.array(T_world_hand, np.float64)
        self.direction_hand = self.T[:3, :3].T @ _unit(direction_world)
        self.mode = "execute"
        self.recoveries = 0
        self.failure = ""
        self.cycle_start = self.T[:3, 3].copy()
        self.history: deque = deque(maxlen=settings.stuck_window)

    @property
    def direction_world(self) -> np.ndarray:
        return self.T[:3, :3] @ self.direction_hand

    def displacement(self, markers_hand: np.ndarray) -> float:
        """Mean marker displacement from the reference (m)."""
        return float(np.linalg.norm(markers_hand - self.reference, axis=1).mean())

    def step(self, markers_hand: np.ndarray) -> np.ndarray:
        s = self.settings
        shear = self.displacement(markers_hand)
        if self.mode == "execute" and shear > s.recover_threshold:
            self.mode = "recover"
            self.recoveries += 1
        elif self.mode == "recover" and shear < s.execute_ratio * s.recover_threshold:
            self.mode = "execute"
            net = self.T[:3, 3] - self.cycle_start
            if np.linalg.norm(net) >= s.min_update:
                self.direction_hand = self.T[:3, :3].T @ _unit(net)
            self.cycle_start = self.T[:3, 3].copy()
        if self.mode == "execute":
            self.T[:3, 3] += s.step * self.direction_world
        else:
            self.T = self.T @ self.correction(markers_hand)
        self.history.append(self.T[:3, 3].copy())
        if len(self.history) == s.stuck_window and \
                np.linalg.norm(self.history[-1] - self.history[0]) < s.stuck_distance:
            self.failure = (f"stuck: the hand moved less than {s.stuck_distance * 1e3:.1f} mm "
                            f"in {s.stuck_window} ticks")
        return self.T

    def correction(self, markers_hand: np.ndarray) -> np.ndarray:
        """T_delta (4, 4) in the hand frame: Kabsch of reference -> current markers, scaled
        down (rotation and translation together) to at most max_recover_step."""
        fit = rigid_fit(self.reference, markers_hand)
        T_delta = np.eye(4)
        if not bool(fit.valid):
            return T_delta
        T_delta[:3, :3], T_delta[:3, 3] = fit.R, fit.t
        length = float(np.linalg.norm(fit.t))
        if length > self.settings.max_recover_step:
            f = self.settings.max_recover_step / length
            rotvec = rotation_vector(fit.R) * f
            angle = float(np.linalg.norm(rotvec))
            T_delta[:3, :3] = (axis_angle_to_matrix(rotvec / angle, angle) if angle > 1e-12
                               else np.eye(3))
            T_delta[:3, 3] = fit.t * f
        return T_delta


class OpenLoopController:
    """Straight-line motion of `step` per tick along the initial direction, orientation kept."""

    name = "open_loop"

    def __init__(self, T_world_hand: np.ndarray, direction_world: np.ndarray,
                 step: float = 3e-4) -> None:
        self.T = np.array(T_world_hand, np.float64)
        self.direction = _unit(direction_world)
        self.step_length = float(step)
        self.recoveries = 0
        self.failure = ""
        self.mode = "execute"

    def step(self, markers_hand: np.ndarray) -> np.ndarray:
        self.T[:3, 3] += self.step_length * self.direction
        return self.T


class OracleController:
    """The kinematics oracle: the hand moves rigidly with the true joint, `step` of arc
    length per tick (joint axis (3,) and origin (3,) in the world frame, sign = opening sense)."""

    name = "oracle"

    def __init__(self, T_world_hand: np.ndarray, joint_type: str, axis_world, origin_world,
                 sign: float, step: float = 3e-4) -> None:
        self.T = np.array(T_world_hand, np.float64)
        self.joint_type = joint_type
        self.axis = _unit(axis_world)
        self.origin = np.asarray(origin_world, np.float64)
        self.sign = float(sign)
        self.step_length = float(step)
        self.recoveries = 0
        self.failure = ""
        self.mode = "execute"

    def step(self, markers_hand: np.ndarray) -> np.ndarray:
        if self.joint_type == "revolute":
            lever = self.T[:3, 3] - self.origin
            radius = float(np.linalg.norm(lever - (lever @ self.axis) * self.axis))
            amount = self.step_length / max(radius, 1e-3)
        else:
            amount = self.step_length
        motion = joint_transform(self.joint_type, self.axis, self.origin, self.sign * amount)
        self.T = motion @ self.T
        return self.T


CONTROLLERS = ("tacman", "open_loop", "oracle")


def build_controller(name: str, cfg: Mapping, reference_markers: np.ndarray,
                     T_world_hand: np.ndarray, direction_world: np.ndarray, joint: Mapping):
    """A controller by name from its config node (`control.controllers.<name>`); `joint`
    (type, axis, origin, sign; world frame) is read by the oracle only."""
    if name == "tacman":
        return TacManController(reference_markers, T_world_hand, direction_world,
                                TacManSettings(**cfg))
    if name == "open_loop":
        return OpenLoopController(T_world_hand, direction_world, **cfg)
    if name == "oracle":
        return OracleController(T_world_hand, joint["type"], joint["axis"], joint["origin"],
                                joint["sign"], **cfg)
    raise ValueError(f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}")
