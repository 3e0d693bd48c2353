# Detection training data: the COCO export (coco/<split>/) of a vitacman-build dataset root;
# images resized to the network's input size. Train/val are the manifest's splits.
_target_: vitacman.data.detection.DetectionDataModule
dataset: ${paths.data_dir}/datasets/smoke_procedural_seed0   # a vitacman-build root
more_datasets: []          # more roots: their train splits join the training images (val stays)
image_size: ${model.net.image_size}
batch_size: 8
num_workers: 2
seed: ${seed}
augment:                    # training only
  crop_scale: [0.75, 1.0]   # random crop keeping this fraction of each side
  hflip: 0.5
  brightness: 0.2
  contrast: 0.2
  min_box_px: 2.0           # boxes cut below this width/height by the crop are dropped
crops: null                 # a PartCropDataset config: train the handle detector on part crops
