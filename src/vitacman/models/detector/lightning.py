"""LightningModule of the part detector (`model.kind: detector`).

Hyper-parameters are plain dicts (`model` = {name, kind, net}, `optim`, `metrics`, `loss`), so
checkpoints load with `torch.load(weights_only=True)`. Optimiser: AdamW with `optim.lr` on the
head and `optim.lr * optim.backbone_lr_scale` on the backbone, `weight_decay`, an optional
linear warm-up of `warmup_steps` and a cosine schedule over the run (`scheduler: cosine`).

Logged: `train/` and `val/` `loss` (weighted sum over decoder layers) and the last layer's
`class`, `bbox`, `giou` terms (with `model.net.head.query_selection` also `proposal`, the
encoder proposals' weighted loss); after each validation epoch the COCO box metrics of the val set
(`val/mAP`, `val/AP50`, `val/AP75`, `val/APs`, `val/APm`, `val/APl`; -1 where undefined),
with the predictions post-processed at `metrics.score_threshold`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import lightning.pytorch as pl
import torch

from vitacman.models.detector.losses import SetCriterion
from vitacman.models.detector.metrics import METRICS, coco_map, detections_to_results
from vitacman.models.detector.net import build_detector
from vitacman.models.detector.predictor import DEFAULT_POSTPROCESS, postprocess

DEFAULT_OPTIM = {"lr": 1e-4, "backbone_lr_scale": 1.0, "weight_decay": 1e-4,
                 "scheduler": None, "warmup_steps": 0}
DEFAULT_METRICS = {"score_threshold": 0.01}


class DetectorModule(pl.LightningModule):
    def __init__(self, model: Mapping, optim: Mapping | None = None,
                 metrics: Mapping | None = None, loss: Mapping | None = None):
        super().__init__()
        self.save_hyperparameters()
        self.model_name = model["name"]
        self.net = build_detector(model["net"])
        self.criterion = SetCriterion(**(loss or {}))
        self.optim = {**DEFAULT_OPTIM, **(optim or {})}
        self.metric_cfg = {**DEFAULT_METRICS, **(metrics or {})}
        self.postprocess = {**DEFAULT_POSTPROCESS, **(model["net"].get("postprocess") or {}),
                            "score_threshold": self.metric_cfg["score_threshold"]}
        self._results: list[dict] = []

    def forward(self, images: torch.Tensor) -> dict[str, torch.Tensor]:
        return self.net(images)

    def _step(self, batch, split: str) -> tuple[torch.Tensor, dict]:
        out = self(batch["images"])
        terms = self.criterion(out, batch["targets"])
        self.log_dict({f"{split}/{k}": v for k, v in terms.items()}, prog_bar=split == "val",
                      batch_size=len(batch["images"]), on_step=split == "train", on_epoch=True,
                      sync_dist=True)
        return terms["loss"], out

    def training_step(self, batch, batch_idx):
        return self._step(batch, "train")[0]

    def on_train_epoch_start(self) -> None:
        dm = getattr(self.trainer, "datamodule", None)
        if dm is not None and getattr(dm, "train_set", None) is not None:
            dm.train_set.set_epoch(self.current_epoch)

    def on_validation_epoch_start(self) -> None:
        self._results = []

    def validation_step(self, batch, batch_idx):
        loss, out = self._step(batch, "val")
        logits, boxes = out["logits"][-1].detach().cpu(), out["boxes"][-1].detach().cpu()
        for i, image_id in enumerate(batch["image_ids"].tolist()):
            size = tuple(int(s) for s in batch["orig_sizes"][i])
            dets = postprocess(logits[i], boxes[i], size, self.postprocess)
            self._results += detections_to_results(dets, image_id)
        return loss

    def on_validation_epoch_end(self) -> None:
        dm = getattr(self.trainer, "datamodule", None)
        if dm is None or getattr(dm, "val_set", None) is None or self.trainer.sanity_checking:
            return
        scores = coco_map(dm.val_set.ground_truth(), self._results)["all"]
        self.log_dict({f"val/{m}": (-1.0 if scores[m] is None else scores[m]) for m in METRICS},
                      prog_bar=False, sync_dist=True)

    def configure_optimizers(self):
        backbone = [p for p in self.net.backbone.parameters() if p.requires_grad]
        head = [p for n, p in self.net.named_parameters()
                if p.requires_grad and not n.startswith("backbone.")]
        lr = float(self.optim["lr"])
        opt = torch.optim.AdamW(
            [{"params": head, "lr": lr},
             {"params": backbone, "lr": lr * float(self.optim["backbone_lr_scale"])}],
            weight_decay=float(self.optim["weight_decay"]))
        warmup = int(self.optim["warmup_steps"])
        cosine = self.optim.get("scheduler") == "cosine"
        if not warmup and not cosine:
            return opt
        total = max(1, int(self.trainer.estimated_stepping_batches))

        def factor(step: int) -> float:
            if step < warmup:
                return (step + 1) / warmup
            if not cosine:
                return 1.0
            progress = min(1.0, (step - warmup) / max(1, total - warmup))
            return 0.5 * (1 + math.cos(math.pi * progress))

        sched = torch.optim.lr_scheduler.LambdaLR(opt, factor)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}
