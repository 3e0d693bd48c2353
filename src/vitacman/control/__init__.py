"""Tactile control: Tac-Man's contact-regulating controller, baselines and the rollout loop."""

from vitacman.control.controller import (
    CONTROLLERS,
    OpenLoopController,
    OracleController,
    TacManController,
    TacManSettings,
    build_controller,
)
from vitacman.control.handle_grasp import HandleGrasp, handle_grasp
from vitacman.control.physics import ObjectPhysics, PhysicsSettings
from vitacman.control.rollout import (
    Recorder,
    RolloutConfig,
    RolloutResult,
    RolloutWorld,
    SuccessSettings,
    run_rollout,
)

__all__ = [
    "CONTROLLERS", "HandleGrasp", "ObjectPhysics", "OpenLoopController", "OracleController",
    "PhysicsSettings", "Recorder", "RolloutConfig", "RolloutResult", "RolloutWorld",
    "SuccessSettings", "TacManController", "TacManSettings", "build_controller",
    "handle_grasp", "run_rollout",
]
