# Primary config of vitacman-assets.
defaults:
  - paths: default
  - hydra: default
  - _self_
  - experiment: null

task_name: assets
seed: 0
