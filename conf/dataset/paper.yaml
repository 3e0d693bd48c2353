# The paper's scale: 385 PartNet-Mobility objects (assets=partnet_mobility), up to 72 views each,
# ray traced (render=rt), 640x480, the paper's category split: ~27,700 views. At ~0.6 s per view
# (1 spp, 2 CPU cores) plus ~0.15 s of labelling that is ~6 CPU-hours per spp-1 pass; on GPUs
# it is minutes per shard. 64 shards: one SLURM job each.
defaults:
  - smoke

name: paper
views_per_object: 72
n_shards: 64
max_objects_per_split_category: null
max_points: 16384
min_visible_points: 200
