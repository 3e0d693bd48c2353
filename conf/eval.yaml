# Primary config of vitacman-eval.
defaults:
  - paths: default
  - hydra: default
  - logger: none
  - eval: direction
  - _self_
  - experiment: null
  - hparams_search: null   # hparams_search=direction_estimator: choose on val (-m, Optuna)

task_name: eval
seed: 0
