"""LightningModules of the flow models: the Vi-TacMan flow net (and its no-normal ablation,
the same module with other input features) and FlowBot3D.

Hyper-parameters are plain dicts (`model`, `optim`, `metrics`), so a Lightning checkpoint
holds only tensors and containers and loads with `torch.load(weights_only=True)`.

Logged per split (`train/`, `val/`): `loss` and its terms (`magnitude`, `direction` for
Vi-TacMan; `mse` for FlowBot3D). Validation also logs `epe` (mean end-point error on the movable
points: metres for Vi-TacMan, normalised units for FlowBot3D) and `angle_deg`: the angle
between the direction that the model's estimator (`VitacmanEstimator`, or
`FlowBot3DEstimator` for FlowBot3D) derives from the predicted flow at the movable points'
centroid and the true direction there (`geometry.joint_direction`), over the first
`metrics.angle_samples` val samples of each epoch; an invalid estimate counts as 180 deg and is
also counted in `angle_invalid` (the fraction).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import lightning.pytorch as pl
import numpy as np
import torch

from vitacman.models.losses import (
    end_point_error,
    flowbot3d_loss,
    normalize_flow,
    vitacman_flow_loss,
)
from vitacman.models.nets import build_net

DEFAULT_OPTIM = {"lr": 1e-3, "weight_decay": 1e-2, "scheduler": None}
DEFAULT_METRICS = {"angle_samples": 16, "estimator": {}}


class FlowModule(pl.LightningModule):
    def __init__(self, model: Mapping, optim: Mapping | None = None,
                 metrics: Mapping | None = None, loss: Mapping | None = None,
                 data: Mapping | None = None):
        """`data`: what the net was trained on ({"num_points": points per cloud}), recorded in
        its checkpoints; None for nets of older runs."""
        super().__init__()
        self.save_hyperparameters()
        self.model_name = model["name"]
        self.kind = model.get("kind", "vitacman")
        self.net = build_net(model)
        self.optim = {**DEFAULT_OPTIM, **(optim or {})}
        self.metric_cfg = {**DEFAULT_METRICS, **(metrics or {})}
        self.loss_cfg = dict(loss or {})
        self._angles: list[float] = []
        self._invalid = 0

    # --- model ------------------------------------------------------------------------------
    def forward(self, points, normals, mask) -> torch.Tensor:
        return self.net(points, normals, mask)

    def target(self, batch) -> torch.Tensor:
        """What the network regresses: the flow (metres) or FlowBot3D's normalised flow."""
        return normalize_flow(batch["flow"]) if self.kind == "flowbot3d" else batch["flow"]

    def losses(self, pred, target) -> dict[str, torch.Tensor]:
        if self.kind == "flowbot3d":
            return flowbot3d_loss(pred.float(), target)
        return vitacman_flow_loss(pred.float(), target, eps=self.loss_cfg.get("eps", 1e-3))

    # --- steps ------------------------------------------------------------------------------
    def training_step(self, batch, batch_idx):
        terms = self.losses(self(batch["points"], batch["normals"], batch["mask"]),
                            self.target(batch))
        bs = batch["points"].shape[0]
        self.log_dict({f"train/{k}": v for k, v in terms.items()}, prog_bar=False,
                      batch_size=bs, on_step=True, on_epoch=True, sync_dist=True)
        return terms["loss"]

    def on_train_epoch_start(self) -> None:
        dm = getattr(self.trainer, "datamodule", None)
        if dm is not None and getattr(dm, "train_set", None) is not None:
            dm.train_set.set_epoch(self.current_epoch)

    def on_validation_epoch_start(self) -> None:
        self._angles, self._invalid = [], 0

    def validation_step(self, batch, batch_idx):
        pred = self(batch["points"], batch["normals"], batch["mask"]).float()
        target = self.target(batch)
        terms = self.losses(pred, target)
        terms["epe"] = end_point_error(pred, target, batch["mask"])
        bs = batch["points"].shape[0]
        self.log_dict({f"val/{k}": v for k, v in terms.items()}, prog_bar=True,
                      batch_size=bs, on_epoch=True, sync_dist=True)
        self._angle_errors(batch, pred)
        return terms["loss"]

    def on_validation_epoch_end(self) -> None:
        n = len(self._angles)
        if n:
            self.log("val/angle_deg", float(np.mean(self._angles)), sync_dist=True)
            self.log("val/angle_invalid", self._invalid / n, sync_dist=True)

    def _angle_errors(self, batch, pred) -> None:
        from vitacman.direction import FlowBot3DEstimator, VitacmanEstimator
        from vitacman.geometry import joint_direction

        left = int(self.metric_cfg["angle_samples"]) - len(self._angles)
        if left <= 0:
            return
        params = dict((self.metric_cfg.get("estimator") or {}).get(self.kind) or {})
        estimator = (FlowBot3DEstimator(**params) if self.kind == "flowbot3d"
                     else VitacmanEstimator(**params))
        points = batch["points"].detach().cpu().double().numpy()
        flows, masks = pred.detach().cpu().double().numpy(), batch["mask"].cpu().numpy() > 0.5
        for b in range(min(left, len(points))):
            grasp = points[b][masks[b]].mean(0)
            est = estimator.estimate(points[b], None, masks[b], flows[b], grasp)
            jtype = "prismatic" if int(batch["joint_type"][b]) == 1 else "revolute"
            truth = joint_direction(jtype, batch["joint_axis"][b].double().cpu(),
                                    batch["joint_origin"][b].double().cpu(),
                                    torch.from_numpy(grasp), float(batch["open_sign"][b])).numpy()
            if not est.valid or np.linalg.norm(truth) == 0:
                self._invalid += 1
                self._angles.append(180.0)
                continue
            cos = float(np.clip(np.dot(est.direction, truth), -1.0, 1.0))
            self._angles.append(float(np.degrees(np.arccos(cos))))

    def configure_optimizers(self):
        opt = torch.optim.AdamW(self.parameters(), lr=self.optim["lr"],
                                weight_decay=self.optim["weight_decay"])
        if self.optim.get("scheduler") == "cosine":
            sched = torch.optim.lr_scheduler.CosineAnnealingLR(
                opt, T_max=max(1, self.trainer.max_epochs or 1))
            return {"optimizer": opt, "lr_scheduler": sched}
        return opt


# --- checkpoints ------------------------------------------------------------------------------
def export_weights(module: FlowModule, path: str | Path) -> Path:
    """Write {"model": state_dict, "name", "config", "data"}: the released-checkpoint format
    (plus what the net was trained on, `data`, where the module records it)."""
    path = Path(path)
    torch.save({"model": module.net.state_dict(), "name": module.model_name,
                "config": dict(module.hparams["model"]),
                "data": dict(module.hparams.get("data") or {})}, path)
    return path
