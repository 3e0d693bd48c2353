# @package _global_
# The detector at CPU scale: 256x192 input, a 6-block 192-wide ViT/16 trained from scratch
# beside a conv spatial prior (stride 8, 4 residual blocks) whose fine level gives dense
# proposals (every token in a box's centre learns it); the top 50 are the references of a
# 3-layer DETR decoder with IoU-aware (varifocal) scores. 8 epochs: ~14 min on 2 cores.
#   vitacman-train experiment=detector_smoke datamodule.dataset=<a vitacman-build root>
defaults:
  - override /model: detector
  - override /datamodule: coco

model:
  net:
    image_size: [256, 192]
    backbone:
      size: null
      embed_dim: 192
      depth: 6
      num_heads: 3
      layerscale_init: 0.1
    head:
      d_model: 128
      nhead: 4
      enc_layers: 1
      dec_layers: 3
      ffn_dim: 512
      num_queries: 50
      query_selection: true
      spatial_prior: true
      prior_width: 64
      prior_blocks: 4
  loss:
    proposal_assignment: dense
    class_loss: varifocal
  optim:
    lr: 1.0e-3
    weight_decay: 1.0e-4
    scheduler: cosine
    warmup_steps: 50
datamodule:
  batch_size: 8
  num_workers: 1              # one loader process: two starved the two training threads
trainer:
  max_epochs: 8
  gradient_clip_val: 0.1
  log_every_n_steps: 10
checkpoint:
  monitor: val/mAP
  mode: max
