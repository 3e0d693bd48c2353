# @package _global_
# The detector at CPU scale: 256x192 input, a 6-block 192-wide ViT/16 trained from scratch,
# a 3-layer DETR decoder with 30 queries whose reference boxes are the top-30 encoder proposals
# (two-stage query selection: image-dependent from the first step).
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
      num_queries: 30
      query_selection: true
  optim:
    lr: 3.0e-4
    weight_decay: 1.0e-4
    scheduler: cosine
    warmup_steps: 50
datamodule:
  batch_size: 8
  num_workers: 2
trainer:
  max_epochs: 12
  gradient_clip_val: 0.1
  log_every_n_steps: 10
checkpoint:
  monitor: val/mAP
  mode: max
