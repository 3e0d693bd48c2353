# @package _global_
# The paper's detector table: COCO mAP on the held-out categories (dishwasher, door, oven,
# table) of the ray-traced PartNet-Mobility set, with a detector of experiment=detector_paper.
#   vitacman-eval experiment=table_detector_paper eval.checkpoint=<run>/checkpoints/best.ckpt
defaults:
  - override /eval: detection

eval:
  dataset: ${paths.data_dir}/datasets/paper_partnet_mobility_seed${seed}
  split: test
  device: cuda
  batch_size: 16
