# COCO mAP of a trained detector on the held-out split of a built dataset.
#   vitacman-eval eval=detection eval.checkpoint=<run>/checkpoints/best.ckpt \
#       eval.dataset=data/datasets/<name>
defaults:
  - /mask@mask: auto          # the mask stage (SAM2 with mask.sam2.checkpoint, else region)

name: detection
checkpoint: null              # a vitacman-train detector checkpoint (best.ckpt or model.pt)
handle_checkpoint: null       # experiment=detector_handles' checkpoint: the two-stage detector
cascade:                      # its settings (models/detector/cascade.py)
  max_parts: 10               # movable parts per image whose crops are searched for handles
  part_score_threshold: 0.05  # ... scoring at least this
  part_score_power: 0.0       # a handle scores handle score * part score ** this (1: product)
  nms_iou: 0.5                # NMS of the handles found in overlapping crops
  crop_batch_size: 16
dataset: ${paths.data_dir}/datasets/smoke_procedural_seed${seed}   # a vitacman-build root
split: test                   # the held-out categories
categories: null              # only the images of these object categories (null: the split's)
score_threshold: 0.01         # detections kept for AP (COCO wants the whole PR curve)
hflip_tta: null               # true: each detector also sees the mirrored image (2x the batch); null: as recorded
batch_size: 8
device: cpu
progress: true
grid_images: 12               # predictions.png: evenly spaced images of the split
grid_score_threshold: 0.3     # boxes drawn in predictions.png
mask_stage: false             # true: also score masks from the mask stage of eval.mask
mask_score_threshold: 0.3     # detections passed to the mask stage
