# One sample = one rendered view and one of its movable parts, a fixed-size random subset of
# the view's points. Train/val come from the dataset manifest's splits (test is held out).
_target_: vitacman.data.datamodule.FlowDataModule
dataset: ${paths.data_dir}/datasets/smoke_procedural_seed0   # a vitacman-build root (or its manifest.json)
more_datasets: []          # more roots: their train/val views are added to dataset's (a union)
num_points: 8192
batch_size: 32
num_workers: 4
crop_margin: ${oc.select:model.net.crop_margin,null}   # the model's: null, or a window around the part
min_part_points: 50        # parts with fewer stored points in a view are not samples
cache_views: false         # keep decoded views in memory (small datasets, num_workers 0)
torch_threads: null        # torch intra-op threads of the training process; null: torch's default
seed: ${seed}
augment:                   # training only; points, normals, flow and joint rotate together
  rotate_deg: 30.0         # uniform rotation in +-rotate_deg about the camera's vertical (y) axis
  jitter_sigma: 0.002      # m, Gaussian noise on the points
  jitter_clip: 0.01        # m
  scale: [1.0, 1.0]        # uniform factor on points, flow and joint origin ([1, 1]: off)
  dropout_max: 0.0         # input dropout: each point replaced by the first, p ~ U(0, max)
  normal_sigma: 0.0        # Gaussian noise on the unit normals, then renormalised (~ rad)
