# Primary config of vitacman-demo.
defaults:
  - paths: default
  - hydra: default
  - _self_
  - experiment: null

task_name: demo
seed: 0
