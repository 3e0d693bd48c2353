# Primary config of vitacman-train: the flow net (model=flownet), its no-normal ablation
# (model=flownet_no_normal) or FlowBot3D (model=flowbot3d) on a built dataset.
#   vitacman-train experiment=flownet_smoke datamodule.dataset=data/datasets/smoke_procedural_seed0
#   vitacman-train experiment=flownet_paper datamodule.dataset=...            (one GPU)
#   vitacman-train -m experiment=flownet_paper model=flownet,flownet_no_normal seed=0,1,2
#   vitacman-train ... ckpt_path=outputs/train/runs/<time>/checkpoints/last.ckpt   (resume)
#   vitacman-train ... init_from=outputs/train/runs/<time>/checkpoints/best.ckpt   (new run, its weights)
defaults:
  - paths: default
  - hydra: default
  - trainer: cpu
  - logger: wandb
  - model: flownet
  - datamodule: default
  - callbacks: default     # callbacks=early_stopping | lr_monitor | ema | all (conf/callbacks/)
  - _self_
  - experiment: null
  - debug: null            # debug=fdr|overfit|limit|profiler|default (conf/debug/)
  - hparams_search: null   # hparams_search=flownet: an Optuna study of the training (-m)

task_name: train
optimized_metric: null     # a logged metric vitacman-train returns (a study's objective)
seed: 0
ckpt_path: null            # a Lightning checkpoint (last.ckpt) to resume from
init_from: null            # a checkpoint whose network weights start a new run (fresh optimizer,
                           # schedule and epoch count): fine-tuning, or more epochs of a finished run
checkpoint:                # ModelCheckpoint: best (by monitor) and last, in <run dir>/checkpoints
  monitor: val/loss
  mode: min
  save_top_k: 1
