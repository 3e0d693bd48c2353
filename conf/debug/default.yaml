# @package _global_
# Debugging runs (lightning-hydra-template's debug/ group): vitacman-train debug=<name>
#   default   one epoch, anomaly detection, no logger, data in this process
#   fdr       one batch of training and validation (trainer.fast_dev_run), then stop
#   overfit   the same 3 batches over and over: the loss must fall towards 0
#   limit     a few batches per epoch for 3 epochs
#   profiler  one epoch with Lightning's simple profiler (its table at the end)
defaults:
  - override /logger: none

trainer:
  max_epochs: 1
  detect_anomaly: true
datamodule:
  num_workers: 0
