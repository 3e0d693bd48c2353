# Primary config of vitacman-build.
defaults:
  - paths: default
  - hydra: default
  - _self_
  - experiment: null

task_name: build
seed: 0
