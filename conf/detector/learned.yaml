# The trained part detector (vitacman.models.detector): boxes of holdable (1) and movable (2)
# parts. vitacman-infer detector.checkpoint=outputs/train/.../checkpoints/best.ckpt
name: learned
checkpoint: null      # a vitacman-train model=detector checkpoint (best.ckpt or model.pt)
device: cpu
hflip_tta: null           # true: the mirrored image too (2x the batch); null: as the checkpoint records
handle_checkpoint: null   # experiment=detector_handles' checkpoint: handles found on part crops
cascade: {}               # its settings (models/detector/cascade.py DEFAULT_CASCADE)
