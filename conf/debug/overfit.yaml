# @package _global_
# The same 3 training batches every epoch (validation on them too): the loss must fall.
defaults:
  - default

trainer:
  max_epochs: 20
  overfit_batches: 3
