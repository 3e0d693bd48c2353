# Primary config of vitacman-eval.
defaults:
  - paths: default
  - hydra: default
  - logger: none
  - method: vitacman
  - _self_
  - experiment: null

task_name: eval
seed: 0
