# Primary config of vitacman-eval.
defaults:
  - paths: default
  - hydra: default
  - logger: none
  - eval: direction
  - _self_
  - experiment: null

task_name: eval
seed: 0
