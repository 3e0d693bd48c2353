"""FlowBot3D's articulation-flow model (Eisner et al. 2022) as the baseline of the paper.

The same PointNet++ segmentation backbone, given the movable mask as its only feature (the
views here hold one part per sample, FlowBot3D's network predicts the flow of every part),
predicting flow normalised by its largest norm over the part (scale-free), trained with the
per-point squared error (`losses.flowbot3d_loss`). Its direction rule, the flow at the
max-flow point, is `vitacman.direction.FlowBot3DEstimator`.
"""

from __future__ import annotations

from collections.abc import Mapping

from vitacman.models.flownet import PAPER_FP, PAPER_HEAD, PAPER_SA, FlowNet


class FlowBot3DNet(FlowNet):
    """FlowNet layout, mask-only input; its output is a normalised flow (unitless)."""

    normalized_output = True

    def __init__(self, sa=PAPER_SA, fp=PAPER_FP, head=PAPER_HEAD, dropout: float = 0.5,
                 in_features=("mask",), output_scale: float = 1.0, mask_output: bool = False):
        super().__init__(in_features=in_features, sa=sa, fp=fp, head=head, dropout=dropout,
                         output_scale=output_scale, mask_output=mask_output)


def build_flowbot3d(cfg: Mapping) -> FlowBot3DNet:
    return FlowBot3DNet(sa=cfg.get("sa", PAPER_SA), fp=cfg.get("fp", PAPER_FP),
                        head=cfg.get("head", PAPER_HEAD), dropout=cfg.get("dropout", 0.5),
                        in_features=cfg.get("in_features", ("mask",)),
                        output_scale=cfg.get("output_scale", 1.0),
                        mask_output=cfg.get("mask_output", False))
