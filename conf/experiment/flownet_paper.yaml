# @package _global_
# The paper's training: published network sizes, 8192 points, AdamW, batch 32, lr 1e-3, one GPU
# (an H100 in the paper) with bf16 mixed precision.
#   vitacman-train experiment=flownet_paper datamodule.dataset=data/datasets/paper_partnet_mobility_seed0
#   vitacman-train -m experiment=flownet_paper model=flownet,flownet_no_normal seed=0,1,2
defaults:
  - override /trainer: gpu

model:
  optim:
    lr: 1.0e-3
    weight_decay: 1.0e-2
  metrics:
    angle_samples: 64
datamodule:
  dataset: ${paths.data_dir}/datasets/paper_partnet_mobility_seed0
  num_points: 8192
  batch_size: 32
  num_workers: 8
trainer:
  max_epochs: 100
  precision: bf16-mixed
