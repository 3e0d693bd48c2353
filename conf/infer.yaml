# Primary config of vitacman-infer.
defaults:
  - paths: default
  - hydra: default
  - capture: default
  - _self_
  - experiment: null

task_name: infer
seed: 0
