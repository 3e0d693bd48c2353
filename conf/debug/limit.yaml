# @package _global_
# A few batches per epoch, 3 epochs: the whole loop, checkpoints included, in seconds.
defaults:
  - default

trainer:
  max_epochs: 3
  limit_train_batches: 2
  limit_val_batches: 2
