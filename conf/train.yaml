# Primary config of vitacman-train.
defaults:
  - paths: default
  - hydra: default
  - trainer: cpu
  - logger: wandb
  - _self_
  - experiment: null

task_name: train
seed: 0
