# @package _global_
# detector_cpu with the handles at twice the resolution: the 512x384 render goes to the conv
# spatial prior (stride 8: 64x48 fine cells, most handles at least one cell wide) while the ViT
# sees it downsampled to 256x192 (16x12 tokens: detector_cpu's ViT cost; a step costs ~1.5x
# detector_cpu's, the prior and the decoder handling 4x the fine tokens). 5 epochs: ~1 h 40 min
# on 2 cores (test mAP: docs/detector.md's table). Data: det120 rendered at 512x384 (train
# and val, 17 min), evaluated on det20 rendered at 512x384 (its test split):
#   vitacman-build dataset=small dataset.name=det120_512 dataset.root=data/datasets/det120_512_procedural_seed0 \
#       dataset.assets_index=data/assets/procedural/det120_seed_0/index.json dataset.joint_mode=uniform \
#       dataset.views_per_object=12 dataset.max_points=2048 'dataset.splits=[train,val]' \
#       render.width=512 render.height=384
#   vitacman-build dataset=small dataset.name=det20_512 dataset.root=data/datasets/det20_512_procedural_seed0 \
#       dataset.assets_index=data/assets/procedural/det20_seed_0/index.json dataset.joint_mode=uniform \
#       dataset.views_per_object=12 dataset.max_points=2048 render.width=512 render.height=384
#   vitacman-train experiment=detector_hires
defaults:
  - detector_cpu

model:
  net:
    image_size: [512, 384]
    backbone_image_size: [256, 192]
    head:
      prior_stride: 8
datamodule:
  dataset: ${paths.data_dir}/datasets/det120_512_procedural_seed0
trainer:
  max_epochs: 5
  max_time: "00:01:50:00"
