# An exponential moving average of the weights (Lightning's EMAWeightAveraging) whose batch-norm
# statistics are recomputed on the averaged net before every validation
# (vitacman.models.averaging): every validation, best.ckpt, last.ckpt and model.pt hold the
# averaged weights (the raw ones stay in the checkpoint as current_model_state, so a resumed
# run, given callbacks=ema again, goes on from both); the optimiser steps the raw weights.
# `decay` per optimiser step: 0.998 averages over about 500 steps.
#   vitacman-train ... callbacks=ema callbacks.ema.decay=0.999
ema:
  _target_: vitacman.models.averaging.EMAWithBatchNormRefresh
  decay: 0.998
  refresh_batches: 50    # training batches the statistics are measured on, each validation
  use_buffers: false     # statistics measured on the average, not averaged (that breaks nets)
  device: null           # null: the model's at setup, before a GPU move (give cuda on a GPU)
