# @package _global_
# The detector's CPU budget run: detector_smoke's model with per-class query selection, on
# six times det20's training objects (det120: 96 procedural objects per training category,
# 12 views each, 256x192), a cosine schedule over 9 epochs: ~1 h 42 min on 2 cores.
# With det20 (16 objects per category) the same model overfits: its val loss rises after
# ~20 epochs while the training loss keeps falling. docs/detector.md has the figures.
#   vitacman-assets assets.per_category=120 assets.output_dir=data/assets/procedural/det120_seed_0
#   vitacman-build dataset=small dataset.name=det120 dataset.root=data/datasets/det120_procedural_seed0 \
#       dataset.assets_index=data/assets/procedural/det120_seed_0/index.json dataset.joint_mode=uniform \
#       dataset.views_per_object=12 dataset.max_points=2048 'dataset.splits=[train,val]' \
#       render.width=256 render.height=192
#   vitacman-train experiment=detector_cpu      (evaluate on det20's test split: docs/detector.md)
# then 7 more epochs from its weights under a new cosine (1 h 31 min; val 0.201 -> 0.236), the
# two-stage detector's part stage in docs/detector.md's best row:
#   vitacman-train experiment=detector_cpu init_from=<that run>/checkpoints/best.ckpt trainer.max_epochs=7
defaults:
  - detector_smoke

model:
  net:
    head:
      select_per_class: true
datamodule:
  dataset: ${paths.data_dir}/datasets/det120_procedural_seed0
trainer:
  max_epochs: 9
  max_time: "00:01:55:00"    # dd:hh:mm:ss; Lightning stops there, best.ckpt is the best epoch so far
