# Run directories: outputs/<task>/runs/<time> for single runs and
# outputs/<task>/multirun/<time>/<job number> for sweeps (-m).
# Launchers: the default runs jobs one after another; `hydra/launcher=joblib` runs them in
# local processes, `hydra/launcher=submitit_slurm` submits them to a SLURM cluster.
run:
  dir: ${paths.output_dir}/${task_name}/runs/${now:%Y-%m-%d}_${now:%H-%M-%S}
sweep:
  dir: ${paths.output_dir}/${task_name}/multirun/${now:%Y-%m-%d}_${now:%H-%M-%S}
  subdir: ${hydra.job.num}
job:
  chdir: false
  env_set:
    WANDB_DIR: ${hydra:runtime.output_dir}
callbacks:
  # after a multirun of vitacman-eval: aggregate.json/.md over the jobs (seeds) in the sweep dir
  aggregate_seeds:
    _target_: vitacman.eval.aggregate.AggregateSeeds
