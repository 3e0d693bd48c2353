# @package _global_
# The paper's detector training: a DINOv3 backbone (the published sizes: model=detector is
# ViT-S/16, model=detector_base / detector_large the larger ones) fine-tuned with a DETR head,
# AdamW, batch size 2, learning rate 6e-6, one GPU (an H100 in the paper).
#   vitacman-train experiment=detector_paper datamodule.dataset=data/datasets/paper_partnet_mobility_seed0 \
#       model.net.backbone.pretrained=/path/to/dinov3_vits16_pretrain.pth
defaults:
  - override /model: detector
  - override /datamodule: coco
  - override /trainer: gpu

model:
  optim:
    lr: 6.0e-6
    backbone_lr_scale: 1.0
    weight_decay: 1.0e-4
    scheduler: null
datamodule:
  dataset: ${paths.data_dir}/datasets/paper_partnet_mobility_seed0
  batch_size: 2
  num_workers: 8
trainer:
  max_epochs: 50
  gradient_clip_val: 0.1
  precision: bf16-mixed
checkpoint:
  monitor: val/mAP
  mode: max
