# @package _global_
# One batch of training and of validation, then stop (no checkpoint is written).
defaults:
  - default

trainer:
  fast_dev_run: true
