"""Averaged weights with batch-norm statistics of their own.

An exponential moving average of the weights is a net no optimiser step produced: the running
statistics of its batch-norm layers must be measured on it. Averaging them along with the
weights (Lightning's `use_buffers=True`) gives statistics of no net; the mask-only flow nets
collapse under them (val loss 0.31 against 0.15 once recomputed, docs/results/direction_cpu.md).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping

import torch
from lightning.pytorch.callbacks import EMAWeightAveraging
from torch.nn.modules.batchnorm import _BatchNorm


def recompute_batchnorm(module: torch.nn.Module, batches: Iterable[Mapping],
                        max_batches: int) -> int:
    """Measure the running mean and variance of every batch-norm layer of `module` again, as a
    plain average over the first `max_batches` of `batches` (dicts with `points` (B, N, 3),
    `normals` (B, N, 3) and `mask` (B, N)), in train mode, without gradients. The module's
    mode and the layers' momenta are restored. Returns the number of batches used (0, and
    nothing changed, for a module without batch norm)."""
    layers = [m for m in module.modules() if isinstance(m, _BatchNorm)]
    if not layers or max_batches < 1:
        return 0
    momenta, was_training = [m.momentum for m in layers], module.training
    device = next(module.parameters()).device
    for layer in layers:
        layer.reset_running_stats()
        layer.momentum = None  # a cumulative average over the batches
    module.train()
    used = 0
    with torch.no_grad():
        for batch in itertools.islice(batches, max_batches):
            module(*(batch[k].to(device) for k in ("points", "normals", "mask")))
            used += 1
    for layer, momentum in zip(layers, momenta, strict=True):
        layer.momentum = momentum
    module.train(was_training)
    return used


class EMAWithBatchNormRefresh(EMAWeightAveraging):
    """Lightning's exponential moving average of the weights, whose batch-norm statistics are
    recomputed on the averaged net (`recompute_batchnorm`, the first `refresh_batches` batches
    of a fresh training loader) before every validation. Validation, best.ckpt, last.ckpt and
    the exported model.pt hold the averaged weights with those statistics. Give it
    `use_buffers=False`: the statistics are measured, not averaged."""

    def __init__(self, refresh_batches: int = 50, **kwargs):
        super().__init__(**kwargs)
        if refresh_batches < 1:
            raise ValueError(f"refresh_batches must be at least 1, got {refresh_batches}")
        self.refresh_batches = int(refresh_batches)

    def on_validation_epoch_start(self, trainer, pl_module) -> None:
        super().on_validation_epoch_start(trainer, pl_module)  # the averaged weights, swapped in
        if self._average_model is not None:  # back in the average at the epoch's end
            recompute_batchnorm(pl_module, trainer.datamodule.train_dataloader(),
                                self.refresh_batches)
