"""SAPIEN simulation: the articulated scene, camera and joint sampling, rendered view samples."""

from vitacman.sim.vulkan import RenderingUnavailable, check_rendering, use_project_vulkan_driver

use_project_vulkan_driver()

from vitacman.sim.sampling import (  # noqa: E402
    CameraSampling,
    JointSampling,
    closed_state,
    look_at,
    sample_cameras,
    sample_joint_state,
)
from vitacman.sim.scene import ArticulatedScene, RenderSettings, configure_renderer  # noqa: E402
from vitacman.sim.views import ViewSettings, opening_step, render_view  # noqa: E402

__all__ = [
    "ArticulatedScene", "CameraSampling", "JointSampling", "RenderSettings", "RenderingUnavailable",
    "ViewSettings", "check_rendering", "closed_state", "configure_renderer", "look_at",
    "opening_step", "render_view", "sample_cameras", "sample_joint_state",
    "use_project_vulkan_driver",
]
