"""Learned models: PointNet++ ops and the flow networks (Vi-TacMan, its no-normal ablation,
FlowBot3D), their losses and Lightning modules."""

from vitacman.models.flowbot3d import FlowBot3DNet
from vitacman.models.flownet import FlowNet, build_flownet
from vitacman.models.losses import flowbot3d_loss, normalize_flow, vitacman_flow_loss

__all__ = ["FlowBot3DNet", "FlowNet", "build_flownet", "flowbot3d_loss", "normalize_flow",
           "vitacman_flow_loss"]
