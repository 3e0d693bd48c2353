# Early stopping and the learning-rate monitor together.
defaults:
  - early_stopping
  - lr_monitor
  - _self_
