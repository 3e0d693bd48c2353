# @package _global_
# detector_cpu with the handles at twice the resolution: the 512x384 render goes to the conv
# spatial prior (stride 8: 64x48 fine cells, most handles at least one cell wide) while the ViT
# sees it downsampled to 256x192 (16x12 tokens, detector_cpu's cost). Data: det120 rendered
# at 512x384 (train and val); evaluate on det20_512's test split.
#   vitacman-build dataset=small dataset.name=det120_512 dataset.root=data/datasets/det120_512_procedural_seed0 \
#       dataset.assets_index=data/assets/procedural/det120_seed_0/index.json dataset.joint_mode=uniform \
#       dataset.views_per_object=12 dataset.max_points=2048 'dataset.splits=[train,val]' \
#       render.width=512 render.height=384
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
