# Weights & Biases, offline by default: runs are written under the run directory and can be
# uploaded later with `wandb sync`. Set logger.wandb.offline=false to log online.
wandb:
  _target_: lightning.pytorch.loggers.WandbLogger
  project: vitacman
  name: ${task_name}
  save_dir: ${paths.run_dir}
  offline: true
  log_model: false
