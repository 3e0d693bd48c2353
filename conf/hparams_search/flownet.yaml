# @package _global_
# The flow net's training settings chosen on the val split (Hydra's Optuna sweeper, TPE):
#   vitacman-train -m experiment=flownet_smoke hparams_search=flownet \
#       datamodule.dataset=<build> model=flownet
# Each trial trains one setting and returns `optimized_metric` at the end of its training:
# val/angle_deg, the direction error of the model's estimator on the val views (training
# categories; an invalid estimate counts 180 deg). The sweep folder keeps
# optimization_results.yaml; pass its best_params to the final training as overrides.
# Trials are whole trainings: give them a budget (trainer.max_time) the study can afford.
defaults:
  - override /hydra/sweeper: optuna
  - override /hydra/sweeper/sampler: tpe

task_name: hparams_search_train
optimized_metric: val/angle_deg

hydra:
  sweeper:
    direction: minimize
    study_name: ${model.name}_training
    n_trials: 12
    n_jobs: 1
    sampler:
      seed: ${seed}
      n_startup_trials: 6
    params:
      model.optim.lr: interval(0.0003, 0.003)
      model.optim.weight_decay: interval(0.0, 0.05)
      model.net.dropout: choice(0.0, 0.2, 0.5)
