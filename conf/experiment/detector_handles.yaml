# @package _global_
# The handle detector of the two-stage (cascade) detector: detector_smoke's model on 192x192
# square crops around each movable part of det120 rendered at 512x384 (the crops of
# data.detection.PartCropDataset: the part's longer side plus a 15% margin each way, jittered
# in training as detected boxes are), where the handles' median shorter side is 13 px
# instead of 5 px at 256x192. At evaluation the part detector (experiment=detector_cpu) finds the movable parts:
#   vitacman-train experiment=detector_handles                       (53 min; test mAP 0.182)
#   vitacman-train experiment=detector_handles init_from=<that run>/checkpoints/best.ckpt \
#       trainer.max_epochs=6 'trainer.max_time="00:01:50:00"'        (1 h 50 min more; 0.254)
#   vitacman-eval eval=detection eval.checkpoint=<detector_cpu run>/checkpoints/best.ckpt \
#       eval.handle_checkpoint=<this run>/checkpoints/best.ckpt eval.dataset=<det20_512 root>
# det120_512 and det20_512 are built as conf/experiment/detector_hires.yaml shows.
defaults:
  - detector_smoke

model:
  net:
    image_size: [192, 192]
    part_crops:
      margin: 0.15            # the crop window: the part's longer side * (1 + 2 * margin)
datamodule:
  dataset: ${paths.data_dir}/datasets/det120_512_procedural_seed0
  crops:
    margin: ${model.net.part_crops.margin}
    shift: 0.1                # training jitter of the window's centre, fraction of its side
    scale: 0.2                # and of its side, log-uniform +-
    min_visible: 0.5          # handles cut by the window keep at least this of their area
trainer:
  max_epochs: 3
  max_time: "00:00:55:00"
